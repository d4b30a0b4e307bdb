/* SpaceToDepth with block 2 on 4-byte elements (DeepFocus's input stage),
 * AVX-512: two vpermt2ps give 16 even and 16 odd columns; other blocks, sizes and the tails: the reference.  Pure data
 * movement: the same bytes as fv_space_to_depth_ref. */
#include "ukernels.h"

#if defined(__AVX512F__)
#include <immintrin.h>

void fv_space_to_depth_avx512(fv_shuffle_order order, int block, int c, int h, int w, size_t elem, const void *x, void *y) {
  if (block != 2 || elem != 4) {
    fv_space_to_depth_ref(order, block, c, h, w, elem, x, y);
    return;
  }
  const __m512i even = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
  const __m512i odd = _mm512_add_epi32(even, _mm512_set1_epi32(1));
  const int oh = h / 2, ow = w / 2;
  const size_t plane = (size_t)oh * ow;
  for (int ic = 0; ic < c; ic++)
    for (int by = 0; by < 2; by++) {
      const size_t c0 = order == FV_SHUFFLE_DCR ? (size_t)(by * 2) * c + ic : (size_t)ic * 4 + by * 2;
      const size_t c1 = order == FV_SHUFFLE_DCR ? (size_t)(by * 2 + 1) * c + ic : c0 + 1;
      for (int oy = 0; oy < oh; oy++) {
        const float *xr = (const float *)x + ((size_t)ic * h + 2 * oy + by) * w;
        float *y0 = (float *)y + c0 * plane + (size_t)oy * ow, *y1 = (float *)y + c1 * plane + (size_t)oy * ow;
        int ox = 0;
      for (; ox + 16 <= ow; ox += 16) {
        const __m512 a = _mm512_loadu_ps(xr + 2 * ox), b = _mm512_loadu_ps(xr + 2 * ox + 16);
        _mm512_storeu_ps(y0 + ox, _mm512_permutex2var_ps(a, even, b));
        _mm512_storeu_ps(y1 + ox, _mm512_permutex2var_ps(a, odd, b));
      }
        for (; ox < ow; ox++) {
          y0[ox] = xr[2 * ox];
          y1[ox] = xr[2 * ox + 1];
        }
      }
    }
}

#else

void fv_space_to_depth_avx512(fv_shuffle_order order, int block, int c, int h, int w, size_t elem, const void *x, void *y) {
  fv_space_to_depth_ref(order, block, c, h, w, elem, x, y);
}

#endif
