/* The sanitising rule for float graph inputs (docs/numerics.md, "Graph
 * inputs"): every value is clamped to [-FV_INPUT_LIMIT, FV_INPUT_LIMIT], so
 * +-Inf and out-of-domain magnitudes become +-FV_INPUT_LIMIT; NaN passes
 * (IEEE semantics through the float input stage, which keeps it local: every
 * edge into fp16 or int8 maps NaN to 0).  Every precision applies it, in the
 * interpreter and in generated code, before the first node reads an input. */
#include "fovea/kernels.h"

size_t fv_sanitize_f32_ref(const float *x, size_t n, float *y) {
  size_t changed = 0;
  for (size_t i = 0; i < n; i++) {
    float v = x[i];
    if (v > FV_INPUT_LIMIT) v = FV_INPUT_LIMIT, changed++;
    else if (v < -FV_INPUT_LIMIT) v = -FV_INPUT_LIMIT, changed++;
    y[i] = v;
  }
  return changed;
}
