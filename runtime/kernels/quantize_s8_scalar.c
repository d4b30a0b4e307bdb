/* The float boundary conversions, portable C: the reference kernels
 * themselves (quantize_ref.c), which are already a plain loop per element. */
#include "ukernels.h"

void fv_quantize_s8_scalar(const float *x, size_t n, float scale, int32_t zp, int8_t *y) {
  fv_quantize_s8_ref(x, n, scale, zp, y);
}

void fv_dequantize_s8_scalar(const int8_t *x, size_t n, float scale, int32_t zp, float *y) {
  fv_dequantize_s8_ref(x, n, scale, zp, y);
}
