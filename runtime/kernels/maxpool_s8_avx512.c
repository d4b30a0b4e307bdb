/* int8 max pooling, any window, stride and padding, AVX-512 BW: the separable
 * driver (maxpool_s8.h) with 64-byte vpmaxsb loops and masked tails; stride 2
 * keeps the even bytes by vpmovwb.  Bit-exact with fv_pool2d_s8_ref (FV_POOL_MAX). */
#include "maxpool_s8.h"

#if defined(__AVX512F__) && defined(__AVX512BW__) && defined(__AVX512VL__)
#include <immintrin.h>

static inline __mmask64 first(int n) { return _cvtu64_mask64(n >= 64 ? ~0ull : (1ull << n) - 1); }

static void max3_avx512(const int8_t *a, const int8_t *b, const int8_t *c, int8_t *y, int n) {
  for (int i = 0; i < n; i += 64) {
    const __mmask64 k = first(n - i);
    const __m512i m = _mm512_max_epi8(_mm512_maskz_loadu_epi8(k, a + i), _mm512_maskz_loadu_epi8(k, b + i));
    _mm512_mask_storeu_epi8(y + i, k, _mm512_max_epi8(m, _mm512_maskz_loadu_epi8(k, c + i)));
  }
}

static inline __m512i load(const int8_t *p) { return _mm512_loadu_si512((const void *)p); }

static void window_max_avx512(const int8_t *x, int k, int8_t *y, int n) {
  int j = 0;
  if (k == 3)  /* the common window, unrolled, full vectors */
    for (; j + 64 <= n; j += 64)
      _mm512_storeu_si512(y + j, _mm512_max_epi8(_mm512_max_epi8(load(x + j), load(x + j + 1)), load(x + j + 2)));
  for (; j < n; j += 64) {
    const __mmask64 m = first(n - j);
    __m512i v = _mm512_maskz_loadu_epi8(m, x + j);
    for (int i = 1; i < k; i++) v = _mm512_max_epi8(v, _mm512_maskz_loadu_epi8(m, x + j + i));
    _mm512_mask_storeu_epi8(y + j, m, v);
  }
}

static void evens_avx512(const int8_t *x, int8_t *y, int n) {
  for (int j = 0; j < n; j += 32) {
    const int left = n - j < 32 ? n - j : 32;
    const __m512i v = _mm512_maskz_loadu_epi8(first(2 * left - 1), x + 2 * j);  /* the last odd byte is not read */
    _mm512_mask_cvtepi16_storeu_epi8(y + j, (__mmask32)(left == 32 ? ~0u : (1u << left) - 1), v);
  }
}

void fv_maxpool_s8_avx512(const fv_pool2d_params *p, const int8_t *x, int8_t *y, int r0, int r1) {
  fv_maxpool_s8_with(max3_avx512, window_max_avx512, evens_avx512, p, x, y, r0, r1);
}

#else

void fv_maxpool_s8_avx512(const fv_pool2d_params *p, const int8_t *x, int8_t *y, int r0, int r1) {
  fv_maxpool_s8_scalar(p, x, y, r0, r1);
}

#endif
