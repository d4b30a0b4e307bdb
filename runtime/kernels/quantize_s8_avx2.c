/* The float boundary conversions, AVX2: the reference's operations per lane
 * (IEEE division, truncation, the exact half-away test, saturating packs after
 * a clamp that makes them exact).  Bit-exact with fv_quantize_s8_ref and
 * fv_dequantize_s8_ref. */
#include "ukernels.h"

#if defined(__AVX2__)
#include <immintrin.h>

static inline __m256i quant8(__m256 x, __m256 scale, __m256i zp) {
  __m256 r = _mm256_div_ps(x, scale);
  r = _mm256_andnot_ps(_mm256_cmp_ps(x, x, _CMP_UNORD_Q), r);  /* NaN -> +0 */
  r = _mm256_min_ps(_mm256_max_ps(r, _mm256_set1_ps(-512.0f)), _mm256_set1_ps(512.0f));
  const __m256 t = _mm256_round_ps(r, _MM_FROUND_TO_ZERO | _MM_FROUND_NO_EXC);
  const __m256 d = _mm256_andnot_ps(_mm256_set1_ps(-0.0f), _mm256_sub_ps(r, t));
  const __m256 up = _mm256_cmp_ps(d, _mm256_set1_ps(0.5f), _CMP_GE_OQ);
  const __m256 one = _mm256_blendv_ps(_mm256_set1_ps(1.0f), _mm256_set1_ps(-1.0f),
                                      _mm256_cmp_ps(r, _mm256_setzero_ps(), _CMP_LT_OQ));
  return _mm256_add_epi32(_mm256_cvttps_epi32(_mm256_add_ps(t, _mm256_and_ps(up, one))), zp);
}

void fv_quantize_s8_avx2(const float *x, size_t n, float scale, int32_t zp, int8_t *y) {
  const __m256 s = _mm256_set1_ps(scale);
  const __m256i z = _mm256_set1_epi32(zp), order = _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7);
  size_t i = 0;
  for (; i + 32 <= n; i += 32) {
    const __m256i r0 = quant8(_mm256_loadu_ps(x + i), s, z), r1 = quant8(_mm256_loadu_ps(x + i + 8), s, z);
    const __m256i r2 = quant8(_mm256_loadu_ps(x + i + 16), s, z), r3 = quant8(_mm256_loadu_ps(x + i + 24), s, z);
    const __m256i p = _mm256_packs_epi16(_mm256_packs_epi32(r0, r1), _mm256_packs_epi32(r2, r3));
    _mm256_storeu_si256((__m256i *)(void *)(y + i), _mm256_permutevar8x32_epi32(p, order));
  }
  if (i < n) fv_quantize_s8_ref(x + i, n - i, scale, zp, y + i);
}

void fv_dequantize_s8_avx2(const int8_t *x, size_t n, float scale, int32_t zp, float *y) {
  const __m256 s = _mm256_set1_ps(scale);
  const __m256i z = _mm256_set1_epi32(zp);
  size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    const __m256i q = _mm256_cvtepi8_epi32(_mm_loadl_epi64((const __m128i *)(const void *)(x + i)));
    _mm256_storeu_ps(y + i, _mm256_mul_ps(s, _mm256_cvtepi32_ps(_mm256_sub_epi32(q, z))));
  }
  if (i < n) fv_dequantize_s8_ref(x + i, n - i, scale, zp, y + i);
}

#else

void fv_quantize_s8_avx2(const float *x, size_t n, float scale, int32_t zp, int8_t *y) { fv_quantize_s8_ref(x, n, scale, zp, y); }
void fv_dequantize_s8_avx2(const int8_t *x, size_t n, float scale, int32_t zp, float *y) {
  fv_dequantize_s8_ref(x, n, scale, zp, y);
}

#endif
