#include <math.h>

#include "fovea/fp16.h"
#include "fovea/kernels.h"

float fv_unary_f32(fv_activation act, float x) {
  switch (act.op) {
  case FV_UNARY_IDENTITY: return x;
  case FV_UNARY_RELU: return x > 0.0f ? x : 0.0f;
  case FV_UNARY_LEAKY_RELU: return x >= 0.0f ? x : x * act.alpha;
  case FV_UNARY_CLIP: return x < act.alpha ? act.alpha : (x > act.beta ? act.beta : x);
  case FV_UNARY_ELU: return x > 0.0f ? x : act.alpha * expm1f(x);
  case FV_UNARY_TANH: return tanhf(x);
  case FV_UNARY_SIGMOID: return 1.0f / (1.0f + expf(-x));
  case FV_UNARY_LOG: return logf(x);
  case FV_UNARY_EXP: return expf(x);
  case FV_UNARY_POW: return powf(x, act.alpha);
  case FV_UNARY_ABS: return fabsf(x);
  case FV_UNARY_SQRT: return sqrtf(x);
  case FV_UNARY_NEG: return -x;
  case FV_UNARY_FLOOR: return floorf(x);
  }
  return x;
}

/* The switch out of the loop for the simple operators (fv_unary_f32's
 * expressions, so the same bits); the rest per element. */
void fv_unary_f32_ref(fv_activation act, const float *x, float *y, size_t n) {
  const float al = act.alpha, be = act.beta;
  switch (act.op) {
  case FV_UNARY_IDENTITY: for (size_t i = 0; i < n; i++) y[i] = x[i]; break;
  case FV_UNARY_RELU: for (size_t i = 0; i < n; i++) y[i] = x[i] > 0.0f ? x[i] : 0.0f; break;
  case FV_UNARY_LEAKY_RELU: for (size_t i = 0; i < n; i++) y[i] = x[i] >= 0.0f ? x[i] : x[i] * al; break;
  case FV_UNARY_CLIP: for (size_t i = 0; i < n; i++) y[i] = x[i] < al ? al : (x[i] > be ? be : x[i]); break;
  case FV_UNARY_ABS: for (size_t i = 0; i < n; i++) y[i] = fabsf(x[i]); break;
  case FV_UNARY_NEG: for (size_t i = 0; i < n; i++) y[i] = -x[i]; break;
  case FV_UNARY_LOG: for (size_t i = 0; i < n; i++) y[i] = logf(x[i]); break;
  case FV_UNARY_EXP: for (size_t i = 0; i < n; i++) y[i] = expf(x[i]); break;
  default: for (size_t i = 0; i < n; i++) y[i] = fv_unary_f32(act, x[i]); break;
  }
}

void fv_unary_f16_ref(fv_activation act, const uint16_t *x, uint16_t *y, size_t n) {
  for (size_t i = 0; i < n; i++) y[i] = fv_f16_narrow(fv_unary_f32(act, fv_f16_widen(x[i])));
}
