/* SpaceToDepth with block 2 on 4-byte elements (DeepFocus's input stage),
 * AVX2: vshufps of two vectors and a lane permute give 8 even and 8 odd columns; other blocks, sizes and the tails: the reference.  Pure data
 * movement: the same bytes as fv_space_to_depth_ref. */
#include "ukernels.h"

#if defined(__AVX2__)
#include <immintrin.h>

void fv_space_to_depth_avx2(fv_shuffle_order order, int block, int c, int h, int w, size_t elem, const void *x, void *y) {
  if (block != 2 || elem != 4) {
    fv_space_to_depth_ref(order, block, c, h, w, elem, x, y);
    return;
  }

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
      for (; ox + 8 <= ow; ox += 8) {
        const __m256 a = _mm256_loadu_ps(xr + 2 * ox), b = _mm256_loadu_ps(xr + 2 * ox + 8);
        _mm256_storeu_ps(y0 + ox, _mm256_castpd_ps(_mm256_permute4x64_pd(_mm256_castps_pd(_mm256_shuffle_ps(a, b, 0x88)), 0xd8)));
        _mm256_storeu_ps(y1 + ox, _mm256_castpd_ps(_mm256_permute4x64_pd(_mm256_castps_pd(_mm256_shuffle_ps(a, b, 0xdd)), 0xd8)));
      }
        for (; ox < ow; ox++) {
          y0[ox] = xr[2 * ox];
          y1[ox] = xr[2 * ox + 1];
        }
      }
    }
}

#else

void fv_space_to_depth_avx2(fv_shuffle_order order, int block, int c, int h, int w, size_t elem, const void *x, void *y) {
  fv_space_to_depth_ref(order, block, c, h, w, elem, x, y);
}

#endif
