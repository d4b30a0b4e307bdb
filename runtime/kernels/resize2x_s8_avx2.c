/* int8 nearest resize by 2, AVX2: 16 input bytes unpacked with themselves
 * give 32 output bytes; the second row of each pair is stored from the same
 * registers.  Bit-exact with fv_resize_nearest_ref. */
#include "ukernels.h"

#if defined(__AVX2__)
#include <immintrin.h>

void fv_resize2x_s8_avx2(const int8_t *x, int in_h, int in_w, int8_t *y, int r0, int r1) {
  const int out_w = 2 * in_w;
  for (int r = r0; r < r1; r++) {
    int8_t *yr = y + (size_t)r * out_w;
    const int pair = !(r & 1) && r + 1 < r1;  /* rows r and r + 1 read the same input row */
    const int c = r / (2 * in_h), iy = (r % (2 * in_h)) / 2;
    const int8_t *xr = x + ((size_t)c * in_h + iy) * in_w;
    int ix = 0;
    for (; ix + 32 <= in_w; ix += 32) {
      const __m256i v = _mm256_permute4x64_epi64(_mm256_loadu_si256((const __m256i *)(const void *)(xr + ix)), 0xd8);
      const __m256i lo = _mm256_unpacklo_epi8(v, v), hi = _mm256_unpackhi_epi8(v, v);
      _mm256_storeu_si256((__m256i *)(void *)(yr + 2 * ix), lo);
      _mm256_storeu_si256((__m256i *)(void *)(yr + 2 * ix + 32), hi);
      if (pair) {
        _mm256_storeu_si256((__m256i *)(void *)(yr + out_w + 2 * ix), lo);
        _mm256_storeu_si256((__m256i *)(void *)(yr + out_w + 2 * ix + 32), hi);
      }
    }
    for (; ix < in_w; ix++) {
      yr[2 * ix] = yr[2 * ix + 1] = xr[ix];
      if (pair) yr[out_w + 2 * ix] = yr[out_w + 2 * ix + 1] = xr[ix];
    }
    r += pair;
  }
}

#else

void fv_resize2x_s8_avx2(const int8_t *x, int in_h, int in_w, int8_t *y, int r0, int r1) {
  fv_resize2x_s8_scalar(x, in_h, in_w, y, r0, r1);
}

#endif

void fv_resize2x_s8_rows_avx2(const int8_t *x, fv_rows_view xv, int in_w, int8_t *y, fv_rows_view yv, int c,
                              int oy0, int oy1) {
  fv_resize2x_s8_rows_with(fv_resize2x_s8_avx2, x, xv, in_w, y, yv, c, oy0, oy1);
}
