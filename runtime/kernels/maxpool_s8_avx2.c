/* int8 max pooling, any window, stride and padding, AVX2: the separable driver
 * (maxpool_s8.h) with 32-byte vpmaxsb loops; stride 2 keeps the even bytes by
 * a 16-bit mask and vpackuswb.  Bit-exact with fv_pool2d_s8_ref (FV_POOL_MAX). */
#include "maxpool_s8.h"

#if defined(__AVX2__)
#include <immintrin.h>

static inline __m256i load(const int8_t *p) { return _mm256_loadu_si256((const __m256i *)(const void *)p); }
static inline void store(int8_t *p, __m256i v) { _mm256_storeu_si256((__m256i *)(void *)p, v); }

static void max3_avx2(const int8_t *a, const int8_t *b, const int8_t *c, int8_t *y, int n) {
  int i = 0;
  for (; i + 32 <= n; i += 32) store(y + i, _mm256_max_epi8(_mm256_max_epi8(load(a + i), load(b + i)), load(c + i)));
  fv_max3_s8_from(i, a, b, c, y, n);
}

static void window_max_avx2(const int8_t *x, int k, int8_t *y, int n) {
  int j = 0;
  if (k == 3)  /* the common window, unrolled */
    for (; j + 32 <= n; j += 32) store(y + j, _mm256_max_epi8(_mm256_max_epi8(load(x + j), load(x + j + 1)), load(x + j + 2)));
  for (; j + 32 <= n; j += 32) {
    __m256i m = load(x + j);
    for (int i = 1; i < k; i++) m = _mm256_max_epi8(m, load(x + j + i));
    store(y + j, m);
  }
  fv_window_max_s8_from(j, x, k, y, n);
}

static void evens_avx2(const int8_t *x, int8_t *y, int n) {
  const __m256i lo = _mm256_set1_epi16(0xff);
  int j = 0;
  for (; j + 32 < n; j += 32) {  /* not <=: x holds 2 n - 1 bytes */
    const __m256i p = _mm256_packus_epi16(_mm256_and_si256(load(x + 2 * j), lo), _mm256_and_si256(load(x + 2 * j + 32), lo));
    store(y + j, _mm256_permute4x64_epi64(p, 0xd8));
  }
  fv_evens_s8_from(j, x, y, n);
}

void fv_maxpool_s8_avx2(const fv_pool2d_params *p, const int8_t *x, int8_t *y, int r0, int r1) {
  fv_maxpool_s8_with(max3_avx2, window_max_avx2, evens_avx2, p, x, y, r0, r1);
}

#else

void fv_maxpool_s8_avx2(const fv_pool2d_params *p, const int8_t *x, int8_t *y, int r0, int r1) {
  fv_maxpool_s8_scalar(p, x, y, r0, r1);
}

#endif
