/* int8 max pooling, any window, stride and padding, portable C: the separable
 * driver (maxpool_s8.h) with plain loops.  Bit-exact with fv_pool2d_s8_ref
 * (FV_POOL_MAX). */
#include "maxpool_s8.h"

static void max3_scalar(const int8_t *a, const int8_t *b, const int8_t *c, int8_t *y, int n) {
  fv_max3_s8_from(0, a, b, c, y, n);
}
static void window_max_scalar(const int8_t *x, int k, int8_t *y, int n) { fv_window_max_s8_from(0, x, k, y, n); }
static void evens_scalar(const int8_t *x, int8_t *y, int n) { fv_evens_s8_from(0, x, y, n); }

void fv_maxpool_s8_scalar(const fv_pool2d_params *p, const int8_t *x, int8_t *y, int r0, int r1) {
  fv_maxpool_s8_with(max3_scalar, window_max_scalar, evens_scalar, p, x, y, r0, r1);
}
