/* fp32 elementwise operators of the input and output stages, AVX2: one IEEE
 * operation per lane as the reference does per element; MAX/MIN and the
 * activations by compare and blend, so NaNs and signed zeros come out as in
 * fv_binary_f32_ref / fv_unary_f32 (vmaxps is exactly `a > b ? a : b`).
 * Bit-identical with the reference. */
#include "ukernels.h"

#if defined(__AVX2__)
#include <immintrin.h>

static inline __m256 op8(fv_binary_op op, __m256 u, __m256 v) {
  switch (op) {
  case FV_BINARY_ADD: return _mm256_add_ps(u, v);
  case FV_BINARY_SUB: return _mm256_sub_ps(u, v);
  case FV_BINARY_MUL: return _mm256_mul_ps(u, v);
  case FV_BINARY_DIV: return _mm256_div_ps(u, v);
  case FV_BINARY_MAX: /* u > v || isnan(u) ? u : v */
    return _mm256_blendv_ps(v, u, _mm256_or_ps(_mm256_cmp_ps(u, v, _CMP_GT_OQ), _mm256_cmp_ps(u, u, _CMP_UNORD_Q)));
  case FV_BINARY_MIN:
    return _mm256_blendv_ps(v, u, _mm256_or_ps(_mm256_cmp_ps(u, v, _CMP_LT_OQ), _mm256_cmp_ps(u, u, _CMP_UNORD_Q)));
  default: return u;
  }
}

#define BINARY_LOOP(OP)                                                                                         \
  for (; i + 8 <= n; i += 8)                                                                                    \
    _mm256_storeu_ps(y + i, op8(OP, a_step ? _mm256_loadu_ps(a + i) : a0, b_step ? _mm256_loadu_ps(b + i) : b0))

void fv_binary_f32_avx2(fv_binary_op op, const float *a, int a_step, const float *b, int b_step, float *y, size_t n) {
  if (n == 0) return;  /* an empty band may pass pointers past its buffer: read nothing */
  if (!fv_binary_f32_fast_op(op)) {
    fv_binary_f32_scalar(op, a, a_step, b, b_step, y, n);
    return;
  }
  const __m256 a0 = _mm256_set1_ps(a[0]), b0 = _mm256_set1_ps(b[0]);
  size_t i = 0;
  switch (op) {  /* one loop per operator: the switch in op8 folds away */
  case FV_BINARY_ADD: BINARY_LOOP(FV_BINARY_ADD); break;
  case FV_BINARY_SUB: BINARY_LOOP(FV_BINARY_SUB); break;
  case FV_BINARY_MUL: BINARY_LOOP(FV_BINARY_MUL); break;
  case FV_BINARY_DIV: BINARY_LOOP(FV_BINARY_DIV); break;
  case FV_BINARY_MAX: BINARY_LOOP(FV_BINARY_MAX); break;
  case FV_BINARY_MIN: BINARY_LOOP(FV_BINARY_MIN); break;
  default: break;
  }
  if (i < n) fv_binary_f32_scalar(op, a_step ? a + i : a, a_step, b_step ? b + i : b, b_step, y + i, n - i);
}

static inline __m256 act8(fv_unary_op op, __m256 x, __m256 al, __m256 be) {
  const __m256 zero = _mm256_setzero_ps();
  switch (op) {
  case FV_UNARY_RELU: return _mm256_max_ps(x, zero);  /* x > 0 ? x : 0 */
  case FV_UNARY_LEAKY_RELU: return _mm256_blendv_ps(_mm256_mul_ps(x, al), x, _mm256_cmp_ps(x, zero, _CMP_GE_OQ));
  case FV_UNARY_CLIP: {
    const __m256 t = _mm256_blendv_ps(x, be, _mm256_cmp_ps(x, be, _CMP_GT_OQ));
    return _mm256_blendv_ps(t, al, _mm256_cmp_ps(x, al, _CMP_LT_OQ));
  }
  case FV_UNARY_ABS: return _mm256_andnot_ps(_mm256_set1_ps(-0.0f), x);
  case FV_UNARY_NEG: return _mm256_xor_ps(_mm256_set1_ps(-0.0f), x);
  default: return x;
  }
}

#define UNARY_LOOP(OP) \
  for (; i + 8 <= n; i += 8) _mm256_storeu_ps(y + i, act8(OP, _mm256_loadu_ps(x + i), al, be))

void fv_unary_f32_avx2(fv_activation act, const float *x, float *y, size_t n) {
  const __m256 al = _mm256_set1_ps(act.alpha), be = _mm256_set1_ps(act.beta);
  size_t i = 0;
  switch (act.op) {
  case FV_UNARY_IDENTITY: UNARY_LOOP(FV_UNARY_IDENTITY); break;
  case FV_UNARY_RELU: UNARY_LOOP(FV_UNARY_RELU); break;
  case FV_UNARY_LEAKY_RELU: UNARY_LOOP(FV_UNARY_LEAKY_RELU); break;
  case FV_UNARY_CLIP: UNARY_LOOP(FV_UNARY_CLIP); break;
  case FV_UNARY_ABS: UNARY_LOOP(FV_UNARY_ABS); break;
  case FV_UNARY_NEG: UNARY_LOOP(FV_UNARY_NEG); break;
  default: break;
  }
  if (i < n) fv_unary_f32_ref(act, x + i, y + i, n - i);
}

#else

void fv_binary_f32_avx2(fv_binary_op op, const float *a, int a_step, const float *b, int b_step, float *y, size_t n) {
  fv_binary_f32_scalar(op, a, a_step, b, b_step, y, n);
}
void fv_unary_f32_avx2(fv_activation act, const float *x, float *y, size_t n) { fv_unary_f32_ref(act, x, y, n); }

#endif
