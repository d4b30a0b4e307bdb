/* fp32 elementwise operators of the input and output stages, AVX-512: one
 * IEEE operation per lane as the reference does per element; MAX/MIN and the
 * activations by compare and blend, so NaNs and signed zeros come out as in
 * fv_binary_f32_ref / fv_unary_f32 (vmaxps is exactly `a > b ? a : b`).
 * Bit-identical with the reference. */
#include "ukernels.h"

#if defined(__AVX512F__)
#include <immintrin.h>

static inline __m512 op16(fv_binary_op op, __m512 u, __m512 v) {
  switch (op) {
  case FV_BINARY_ADD: return _mm512_add_ps(u, v);
  case FV_BINARY_SUB: return _mm512_sub_ps(u, v);
  case FV_BINARY_MUL: return _mm512_mul_ps(u, v);
  case FV_BINARY_DIV: return _mm512_div_ps(u, v);
  case FV_BINARY_MAX: /* u > v || isnan(u) ? u : v */
    return _mm512_mask_mov_ps(v, _mm512_cmp_ps_mask(u, v, _CMP_GT_OQ) | _mm512_cmp_ps_mask(u, u, _CMP_UNORD_Q), u);
  case FV_BINARY_MIN:
    return _mm512_mask_mov_ps(v, _mm512_cmp_ps_mask(u, v, _CMP_LT_OQ) | _mm512_cmp_ps_mask(u, u, _CMP_UNORD_Q), u);
  default: return u;
  }
}

#define BINARY_LOOP(OP)                                                                                         \
  for (; i + 16 <= n; i += 16)                                                                                  \
    _mm512_storeu_ps(y + i, op16(OP, a_step ? _mm512_loadu_ps(a + i) : a0, b_step ? _mm512_loadu_ps(b + i) : b0))

void fv_binary_f32_avx512(fv_binary_op op, const float *a, int a_step, const float *b, int b_step, float *y, size_t n) {
  if (n == 0) return;  /* an empty band may pass pointers past its buffer: read nothing */
  if (!fv_binary_f32_fast_op(op)) {
    fv_binary_f32_scalar(op, a, a_step, b, b_step, y, n);
    return;
  }
  const __m512 a0 = _mm512_set1_ps(a[0]), b0 = _mm512_set1_ps(b[0]);
  size_t i = 0;
  switch (op) {  /* one loop per operator: the switch in op16 folds away */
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

static inline __m512 act16(fv_unary_op op, __m512 x, __m512 al, __m512 be) {
  const __m512 zero = _mm512_setzero_ps();
  switch (op) {
  case FV_UNARY_RELU: return _mm512_max_ps(x, zero);  /* x > 0 ? x : 0 */
  case FV_UNARY_LEAKY_RELU: return _mm512_mask_mov_ps(_mm512_mul_ps(x, al), _mm512_cmp_ps_mask(x, zero, _CMP_GE_OQ), x);
  case FV_UNARY_CLIP: {
    const __m512 t = _mm512_mask_mov_ps(x, _mm512_cmp_ps_mask(x, be, _CMP_GT_OQ), be);
    return _mm512_mask_mov_ps(t, _mm512_cmp_ps_mask(x, al, _CMP_LT_OQ), al);
  }
  case FV_UNARY_ABS: return _mm512_castsi512_ps(_mm512_and_si512(_mm512_castps_si512(x), _mm512_set1_epi32(0x7fffffff)));
  case FV_UNARY_NEG: return _mm512_castsi512_ps(_mm512_xor_si512(_mm512_castps_si512(x), _mm512_set1_epi32((int)0x80000000u)));
  default: return x;
  }
}

#define UNARY_LOOP(OP) \
  for (; i + 16 <= n; i += 16) _mm512_storeu_ps(y + i, act16(OP, _mm512_loadu_ps(x + i), al, be))

void fv_unary_f32_avx512(fv_activation act, const float *x, float *y, size_t n) {
  const __m512 al = _mm512_set1_ps(act.alpha), be = _mm512_set1_ps(act.beta);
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

void fv_binary_f32_avx512(fv_binary_op op, const float *a, int a_step, const float *b, int b_step, float *y, size_t n) {
  fv_binary_f32_scalar(op, a, a_step, b, b_step, y, n);
}
void fv_unary_f32_avx512(fv_activation act, const float *x, float *y, size_t n) { fv_unary_f32_ref(act, x, y, n); }

#endif
