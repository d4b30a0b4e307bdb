/* int8 max pooling 2x2 / 2, AVX2: 64 input columns of two rows give 32
 * outputs (vertical max, pair max through a 16-bit shift, vpackuswb of the
 * low bytes).  Bit-exact with fv_pool2d_s8_ref (FV_POOL_MAX). */
#include "ukernels.h"

#if defined(__AVX2__)
#include <immintrin.h>

static inline __m256i pairmax(const int8_t *x0, const int8_t *x1) {
  const __m256i v = _mm256_max_epi8(_mm256_loadu_si256((const __m256i *)(const void *)x0),
                                    _mm256_loadu_si256((const __m256i *)(const void *)x1));
  return _mm256_and_si256(_mm256_max_epi8(v, _mm256_srli_epi16(v, 8)), _mm256_set1_epi16(0xff));
}

void fv_maxpool2x2_s8_avx2(const int8_t *x, int in_h, int in_w, int8_t *y, int out_h, int out_w, int r0, int r1) {
  for (int r = r0; r < r1; r++) {
    const int c = r / out_h, oy = r % out_h;
    const int8_t *x0 = x + ((size_t)c * in_h + 2 * oy) * in_w, *x1 = x0 + in_w;
    int8_t *yr = y + (size_t)r * out_w;
    int ox = 0;
    for (; ox + 32 <= out_w; ox += 32) {
      const __m256i p = _mm256_packus_epi16(pairmax(x0 + 2 * ox, x1 + 2 * ox), pairmax(x0 + 2 * ox + 32, x1 + 2 * ox + 32));
      _mm256_storeu_si256((__m256i *)(void *)(yr + ox), _mm256_permute4x64_epi64(p, 0xd8));
    }
    for (; ox < out_w; ox++) {
      const int8_t a = x0[2 * ox] > x0[2 * ox + 1] ? x0[2 * ox] : x0[2 * ox + 1];
      const int8_t b = x1[2 * ox] > x1[2 * ox + 1] ? x1[2 * ox] : x1[2 * ox + 1];
      yr[ox] = a > b ? a : b;
    }
  }
}

#else

void fv_maxpool2x2_s8_avx2(const int8_t *x, int in_h, int in_w, int8_t *y, int out_h, int out_w, int r0, int r1) {
  fv_maxpool2x2_s8_scalar(x, in_h, in_w, y, out_h, out_w, r0, r1);
}

#endif

void fv_maxpool2x2_s8_rows_avx2(const int8_t *x, fv_rows_view xv, int in_w, int8_t *y, fv_rows_view yv, int out_w, int c,
                                int oy0, int oy1) {
  fv_maxpool2x2_s8_rows_with(fv_maxpool2x2_s8_avx2, x, xv, in_w, y, yv, out_w, c, oy0, oy1);
}
