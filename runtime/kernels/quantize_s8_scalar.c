/* The float boundary conversions, portable C: the reference's per-element
 * arithmetic (fv_quantize_s8_ref, fv_dequantize_s8_ref). */
#include <math.h>

#include "ukernels.h"

void fv_quantize_s8_scalar(const float *x, size_t n, float scale, int32_t zp, int8_t *y) {
  for (size_t i = 0; i < n; i++) {
    float r = isnan(x[i]) ? 0.0f : x[i] / scale;
    r = r < -512.0f ? -512.0f : r > 512.0f ? 512.0f : r;
    float t = truncf(r);
    if (fabsf(r - t) >= 0.5f) t += r < 0 ? -1.0f : 1.0f;
    y[i] = fv_clamp_s8((int32_t)t + zp, -128, 127);
  }
}

void fv_dequantize_s8_scalar(const int8_t *x, size_t n, float scale, int32_t zp, float *y) {
  for (size_t i = 0; i < n; i++) y[i] = scale * (float)(x[i] - zp);
}
