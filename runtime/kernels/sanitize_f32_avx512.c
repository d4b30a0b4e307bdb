/* The graph-input clamp, AVX-512F: as sanitize_f32_avx2.c (bound first, so
 * NaN passes unchanged), the clamped count from the compare masks. */
#include "ukernels.h"

#if defined(__AVX512F__)
#include <immintrin.h>

static inline __m512 clamp16(__m512 v, __m512 lo, __m512 hi, size_t *changed) {
  const __mmask16 out = _mm512_cmp_ps_mask(v, hi, _CMP_GT_OQ) | _mm512_cmp_ps_mask(v, lo, _CMP_LT_OQ);
  *changed += (size_t)__builtin_popcount((unsigned)out);
  return _mm512_min_ps(hi, _mm512_max_ps(lo, v));
}

size_t fv_sanitize_f32_avx512(const float *x, size_t n, float *y) {
  const __m512 lo = _mm512_set1_ps(-FV_INPUT_LIMIT), hi = _mm512_set1_ps(FV_INPUT_LIMIT);
  size_t i = 0, changed = 0;
  for (; i + 32 <= n; i += 32) {
    const __m512 a = clamp16(_mm512_loadu_ps(x + i), lo, hi, &changed);
    const __m512 b = clamp16(_mm512_loadu_ps(x + i + 16), lo, hi, &changed);
    _mm512_storeu_ps(y + i, a);
    _mm512_storeu_ps(y + i + 16, b);
  }
  if (i < n) changed += fv_sanitize_f32_ref(x + i, n - i, y + i);
  return changed;
}

#else

size_t fv_sanitize_f32_avx512(const float *x, size_t n, float *y) { return fv_sanitize_f32_ref(x, n, y); }

#endif
