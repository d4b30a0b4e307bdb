/* The graph-input clamp, AVX2.  max(-L, x) then min(L, .) with the bound as
 * the first operand: on NaN, MAXPS/MINPS return the second operand unchanged,
 * so NaN passes with its payload and every other value (signed zeros,
 * subnormals) is kept or clamped exactly as fv_sanitize_f32_ref does.  The
 * count of clamped values comes from the two ordered compares. */
#include "ukernels.h"

#if defined(__AVX2__)
#include <immintrin.h>

static inline __m256 clamp8(__m256 v, __m256 lo, __m256 hi, size_t *changed) {
  const __m256 out = _mm256_or_ps(_mm256_cmp_ps(v, hi, _CMP_GT_OQ), _mm256_cmp_ps(v, lo, _CMP_LT_OQ));
  *changed += (size_t)__builtin_popcount((unsigned)_mm256_movemask_ps(out));
  return _mm256_min_ps(hi, _mm256_max_ps(lo, v));
}

size_t fv_sanitize_f32_avx2(const float *x, size_t n, float *y) {
  const __m256 lo = _mm256_set1_ps(-FV_INPUT_LIMIT), hi = _mm256_set1_ps(FV_INPUT_LIMIT);
  size_t i = 0, changed = 0;
  for (; i + 16 <= n; i += 16) {
    const __m256 a = clamp8(_mm256_loadu_ps(x + i), lo, hi, &changed);
    const __m256 b = clamp8(_mm256_loadu_ps(x + i + 8), lo, hi, &changed);
    _mm256_storeu_ps(y + i, a);
    _mm256_storeu_ps(y + i + 8, b);
  }
  if (i < n) changed += fv_sanitize_f32_ref(x + i, n - i, y + i);
  return changed;
}

#else

size_t fv_sanitize_f32_avx2(const float *x, size_t n, float *y) { return fv_sanitize_f32_ref(x, n, y); }

#endif
