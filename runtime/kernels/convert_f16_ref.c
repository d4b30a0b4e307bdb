/* Precision changes between int8 and binary16 storage: through float, in
 * chunks, with the int8 edge kernels themselves, so the values are exactly
 * the interpreter's (dequantize then round; widen then quantize). */
#include "fovea/fp16.h"
#include "fovea/kernels.h"

#define CHUNK 256  /* floats on the stack: 1 KiB */

void fv_dequantize_s8_f16_ref(const int8_t *x, size_t n, float scale, int32_t zp, uint16_t *y) {
  float f[CHUNK];
  for (size_t i = 0; i < n; i += CHUNK) {
    const size_t m = n - i < CHUNK ? n - i : CHUNK;
    fv_dequantize_s8_ref(x + i, m, scale, zp, f);
    fv_f32_to_f16_ref(f, m, y + i);
  }
}

void fv_quantize_f16_s8_ref(const uint16_t *x, size_t n, float scale, int32_t zp, int8_t *y) {
  float f[CHUNK];
  for (size_t i = 0; i < n; i += CHUNK) {
    const size_t m = n - i < CHUNK ? n - i : CHUNK;
    fv_f16_to_f32_ref(x + i, m, f);
    fv_quantize_s8_ref(f, m, scale, zp, y + i);
  }
}
