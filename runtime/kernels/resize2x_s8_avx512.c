/* int8 nearest resize by 2, AVX-512: 32 input bytes widened to 16-bit lanes
 * and doubled (v | v << 8) give 64 output bytes; the second row of each pair
 * is stored from the same registers.  Bit-exact with fv_resize_nearest_ref. */
#include "ukernels.h"

#if defined(__AVX512F__) && defined(__AVX512BW__) && defined(__AVX512VL__)
#include <immintrin.h>

void fv_resize2x_s8_avx512(const int8_t *x, int in_h, int in_w, int8_t *y, int r0, int r1) {
  const int out_w = 2 * in_w;
  for (int r = r0; r < r1; r++) {
    int8_t *yr = y + (size_t)r * out_w;
    const int pair = !(r & 1) && r + 1 < r1;  /* rows r and r + 1 read the same input row */
    const int c = r / (2 * in_h), iy = (r % (2 * in_h)) / 2;
    const int8_t *xr = x + ((size_t)c * in_h + iy) * in_w;
    int ix = 0;
    for (; ix + 32 <= in_w; ix += 32) {
      const __m512i w = _mm512_cvtepu8_epi16(_mm256_loadu_si256((const __m256i *)(const void *)(xr + ix)));
      const __m512i d = _mm512_or_si512(w, _mm512_slli_epi16(w, 8));
      _mm512_storeu_si512(yr + 2 * ix, d);
      if (pair) _mm512_storeu_si512(yr + out_w + 2 * ix, d);
    }
    if (ix < in_w) {
      const int left = in_w - ix;
      const __m512i w = _mm512_cvtepu8_epi16(_mm256_maskz_loadu_epi8((__mmask32)((1ull << left) - 1), xr + ix));
      const __m512i d = _mm512_or_si512(w, _mm512_slli_epi16(w, 8));
      const __mmask64 k = _cvtu64_mask64(~0ull >> (64 - 2 * left));
      _mm512_mask_storeu_epi8(yr + 2 * ix, k, d);
      if (pair) _mm512_mask_storeu_epi8(yr + out_w + 2 * ix, k, d);
    }
    r += pair;
  }
}

#else

void fv_resize2x_s8_avx512(const int8_t *x, int in_h, int in_w, int8_t *y, int r0, int r1) {
  fv_resize2x_s8_scalar(x, in_h, in_w, y, r0, r1);
}

#endif

void fv_resize2x_s8_rows_avx512(const int8_t *x, fv_rows_view xv, int in_w, int8_t *y, fv_rows_view yv, int c,
                                int oy0, int oy1) {
  fv_resize2x_s8_rows_with(fv_resize2x_s8_avx512, x, xv, in_w, y, yv, c, oy0, oy1);
}
