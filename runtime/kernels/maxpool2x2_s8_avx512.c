/* int8 max pooling 2x2 / 2, AVX-512: 64 input columns of two rows give 32
 * outputs (vertical max, then each pair of bytes through a 16-bit shift and
 * vpmovwb).  Bit-exact with fv_pool2d_s8_ref (FV_POOL_MAX). */
#include "ukernels.h"

#if defined(__AVX512F__) && defined(__AVX512BW__) && defined(__AVX512VL__)
#include <immintrin.h>

void fv_maxpool2x2_s8_avx512(const int8_t *x, int in_h, int in_w, int8_t *y, int out_h, int out_w, int r0, int r1) {
  for (int r = r0; r < r1; r++) {
    const int c = r / out_h, oy = r % out_h;
    const int8_t *x0 = x + ((size_t)c * in_h + 2 * oy) * in_w, *x1 = x0 + in_w;
    int8_t *yr = y + (size_t)r * out_w;
    int ox = 0;
    for (; ox + 32 <= out_w; ox += 32) {
      const __m512i v = _mm512_max_epi8(_mm512_loadu_si512(x0 + 2 * ox), _mm512_loadu_si512(x1 + 2 * ox));
      const __m512i m = _mm512_max_epi8(v, _mm512_srli_epi16(v, 8));  /* low byte of each pair: its max */
      _mm256_storeu_si256((__m256i *)(void *)(yr + ox), _mm512_cvtepi16_epi8(m));
    }
    if (ox < out_w) {
      const int left = out_w - ox;
      const __mmask64 k = _cvtu64_mask64(~0ull >> (64 - 2 * left));
      const __m512i v = _mm512_max_epi8(_mm512_maskz_loadu_epi8(k, x0 + 2 * ox), _mm512_maskz_loadu_epi8(k, x1 + 2 * ox));
      const __m512i m = _mm512_max_epi8(v, _mm512_srli_epi16(v, 8));
      _mm512_mask_cvtepi16_storeu_epi8(yr + ox, (__mmask32)((1ull << left) - 1), m);
    }
  }
}

#else

void fv_maxpool2x2_s8_avx512(const int8_t *x, int in_h, int in_w, int8_t *y, int out_h, int out_w, int r0, int r1) {
  fv_maxpool2x2_s8_scalar(x, in_h, in_w, y, out_h, out_w, r0, r1);
}

#endif

void fv_maxpool2x2_s8_rows_avx512(const int8_t *x, fv_rows_view xv, int in_w, int8_t *y, fv_rows_view yv, int out_w, int c,
                                  int oy0, int oy1) {
  fv_maxpool2x2_s8_rows_with(fv_maxpool2x2_s8_avx512, x, xv, in_w, y, yv, out_w, c, oy0, oy1);
}
