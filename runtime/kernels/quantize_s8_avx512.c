/* The float boundary conversions, AVX-512: the reference's operations per lane
 * (IEEE division, truncation, the exact half-away test, saturating narrowing
 * after a clamp that makes it exact).  Bit-exact with fv_quantize_s8_ref and
 * fv_dequantize_s8_ref. */
#include "ukernels.h"

#if defined(__AVX512F__) && defined(__AVX512BW__) && defined(__AVX512VL__)
#include <immintrin.h>

static inline __m128i quant16(__m512 x, __m512 scale, __m512i zp) {
  __m512 r = _mm512_div_ps(x, scale);
  r = _mm512_mask_mov_ps(r, _mm512_cmp_ps_mask(x, x, _CMP_UNORD_Q), _mm512_setzero_ps());  /* NaN -> 0 */
  r = _mm512_min_ps(_mm512_max_ps(r, _mm512_set1_ps(-512.0f)), _mm512_set1_ps(512.0f));
  __m512 t = _mm512_roundscale_ps(r, _MM_FROUND_TO_ZERO | _MM_FROUND_NO_EXC);
  const __m512 d = _mm512_abs_ps(_mm512_sub_ps(r, t));
  const __mmask16 up = _mm512_cmp_ps_mask(d, _mm512_set1_ps(0.5f), _CMP_GE_OQ);
  const __mmask16 neg = _mm512_cmp_ps_mask(r, _mm512_setzero_ps(), _CMP_LT_OQ);
  t = _mm512_mask_add_ps(t, up & ~neg, t, _mm512_set1_ps(1.0f));
  t = _mm512_mask_sub_ps(t, up & neg, t, _mm512_set1_ps(1.0f));
  return _mm512_cvtsepi32_epi8(_mm512_add_epi32(_mm512_cvttps_epi32(t), zp));
}

void fv_quantize_s8_avx512(const float *x, size_t n, float scale, int32_t zp, int8_t *y) {
  const __m512 s = _mm512_set1_ps(scale);
  const __m512i z = _mm512_set1_epi32(zp);
  size_t i = 0;
  for (; i + 16 <= n; i += 16) _mm_storeu_si128((__m128i *)(void *)(y + i), quant16(_mm512_loadu_ps(x + i), s, z));
  if (i < n) {
    const __mmask16 k = (__mmask16)((1u << (n - i)) - 1);
    _mm_mask_storeu_epi8(y + i, k, quant16(_mm512_maskz_loadu_ps(k, x + i), s, z));
  }
}

void fv_dequantize_s8_avx512(const int8_t *x, size_t n, float scale, int32_t zp, float *y) {
  const __m512 s = _mm512_set1_ps(scale);
  const __m512i z = _mm512_set1_epi32(zp);
  size_t i = 0;
  for (; i + 16 <= n; i += 16) {
    const __m512i q = _mm512_cvtepi8_epi32(_mm_loadu_si128((const __m128i *)(const void *)(x + i)));
    _mm512_storeu_ps(y + i, _mm512_mul_ps(s, _mm512_cvtepi32_ps(_mm512_sub_epi32(q, z))));
  }
  if (i < n) {
    const __mmask16 k = (__mmask16)((1u << (n - i)) - 1);
    const __m512i q = _mm512_cvtepi8_epi32(_mm_maskz_loadu_epi8(k, x + i));
    _mm512_mask_storeu_ps(y + i, k, _mm512_mul_ps(s, _mm512_cvtepi32_ps(_mm512_sub_epi32(q, z))));
  }
}

#else

void fv_quantize_s8_avx512(const float *x, size_t n, float scale, int32_t zp, int8_t *y) { fv_quantize_s8_ref(x, n, scale, zp, y); }
void fv_dequantize_s8_avx512(const int8_t *x, size_t n, float scale, int32_t zp, float *y) {
  fv_dequantize_s8_ref(x, n, scale, zp, y);
}

#endif
