#include <math.h>

#include "softmax_f32.h"

#include "fovea/fp16.h"

/* Max subtracted first, so large inputs do not overflow expf; y holds the
 * exponentials until the sum is known.  x and y may not overlap. */
void fv_softmax_f32_ref(const float *x, int64_t outer, int64_t n, int64_t inner, float *y) {
  for (int64_t o = 0; o < outer; o++)
    for (int64_t i = 0; i < inner; i++) {
      const float *xs = x + o * n * inner + i;
      float *ys = y + o * n * inner + i;
      float mx = -INFINITY;
      for (int64_t k = 0; k < n; k++) mx = xs[k * inner] > mx ? xs[k * inner] : mx;
      float sum = 0.0f;
      for (int64_t k = 0; k < n; k++) sum += ys[k * inner] = expf(xs[k * inner] - mx);
      for (int64_t k = 0; k < n; k++) ys[k * inner] /= sum;
    }
}

/* fv_softmax_f32_ref's values: each exponential is formed twice, the same
 * expf of the same operands, since binary16 y cannot hold it unrounded. */
void fv_softmax_f16_ref(const uint16_t *x, int64_t outer, int64_t n, int64_t inner, uint16_t *y) {
  for (int64_t o = 0; o < outer; o++)
    for (int64_t i = 0; i < inner; i++) {
      const uint16_t *xs = x + o * n * inner + i;
      uint16_t *ys = y + o * n * inner + i;
      float mx = -INFINITY;
      for (int64_t k = 0; k < n; k++) mx = fv_f16_widen(xs[k * inner]) > mx ? fv_f16_widen(xs[k * inner]) : mx;
      float sum = 0.0f;
      for (int64_t k = 0; k < n; k++) sum += expf(fv_f16_widen(xs[k * inner]) - mx);
      for (int64_t k = 0; k < n; k++) ys[k * inner] = fv_f16_narrow(expf(fv_f16_widen(xs[k * inner]) - mx) / sum);
    }
}
