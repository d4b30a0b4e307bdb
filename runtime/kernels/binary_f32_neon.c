/* fp32 elementwise operators of the input and output stages, NEON on AArch64:
 * one IEEE operation per lane as the reference does per element; MAX/MIN and
 * the activations by compare and select (FMAX/FMIN propagate NaNs, the
 * reference does not).  ARMv7 NEON flushes subnormals: there this is the
 * portable code (binary_f32_scalar.c, fv_unary_f32_ref).  Bit-identical with fv_binary_f32_ref / fv_unary_f32. */
#include "ukernels.h"

#if defined(__ARM_NEON) && defined(__aarch64__)
#include <arm_neon.h>

static inline float32x4_t op4(fv_binary_op op, float32x4_t u, float32x4_t v) {
  switch (op) {
  case FV_BINARY_ADD: return vaddq_f32(u, v);
  case FV_BINARY_SUB: return vsubq_f32(u, v);
  case FV_BINARY_MUL: return vmulq_f32(u, v);
  case FV_BINARY_DIV: return vdivq_f32(u, v);
  case FV_BINARY_MAX: /* u > v || isnan(u) ? u : v */
    return vbslq_f32(vorrq_u32(vcgtq_f32(u, v), vmvnq_u32(vceqq_f32(u, u))), u, v);
  case FV_BINARY_MIN:
    return vbslq_f32(vorrq_u32(vcltq_f32(u, v), vmvnq_u32(vceqq_f32(u, u))), u, v);
  default: return u;
  }
}

#define BINARY_LOOP(OP) \
  for (; i + 4 <= n; i += 4) vst1q_f32(y + i, op4(OP, a_step ? vld1q_f32(a + i) : a0, b_step ? vld1q_f32(b + i) : b0))

void fv_binary_f32_neon(fv_binary_op op, const float *a, int a_step, const float *b, int b_step, float *y, size_t n) {
  if (n == 0) return;  /* an empty band may pass pointers past its buffer: read nothing */
  if (!fv_binary_f32_fast_op(op)) {
    fv_binary_f32_scalar(op, a, a_step, b, b_step, y, n);
    return;
  }
  const float32x4_t a0 = vdupq_n_f32(a[0]), b0 = vdupq_n_f32(b[0]);
  size_t i = 0;
  switch (op) {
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

static inline float32x4_t act4(fv_unary_op op, float32x4_t x, float32x4_t al, float32x4_t be) {
  const float32x4_t zero = vdupq_n_f32(0.0f);
  switch (op) {
  case FV_UNARY_RELU: return vbslq_f32(vcgtq_f32(x, zero), x, zero);
  case FV_UNARY_LEAKY_RELU: return vbslq_f32(vcgeq_f32(x, zero), x, vmulq_f32(x, al));
  case FV_UNARY_CLIP: return vbslq_f32(vcltq_f32(x, al), al, vbslq_f32(vcgtq_f32(x, be), be, x));
  case FV_UNARY_ABS: return vabsq_f32(x);
  case FV_UNARY_NEG: return vnegq_f32(x);
  default: return x;
  }
}

#define UNARY_LOOP(OP) for (; i + 4 <= n; i += 4) vst1q_f32(y + i, act4(OP, vld1q_f32(x + i), al, be))

void fv_unary_f32_neon(fv_activation act, const float *x, float *y, size_t n) {
  const float32x4_t al = vdupq_n_f32(act.alpha), be = vdupq_n_f32(act.beta);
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

void fv_binary_f32_neon(fv_binary_op op, const float *a, int a_step, const float *b, int b_step, float *y, size_t n) {
  fv_binary_f32_scalar(op, a, a_step, b, b_step, y, n);
}
void fv_unary_f32_neon(fv_activation act, const float *x, float *y, size_t n) { fv_unary_f32_ref(act, x, y, n); }

#endif
