/* int8 max pooling 2x2 / 2 without padding, portable C: every window lies
 * inside the input, so no bounds tests (fv_pool2d_s8_ref, FV_POOL_MAX). */
#include "ukernels.h"

static inline int8_t max8(int8_t a, int8_t b) { return a > b ? a : b; }

void fv_maxpool2x2_s8_scalar(const int8_t *x, int in_h, int in_w, int8_t *y, int out_h, int out_w, int r0, int r1) {
  for (int r = r0; r < r1; r++) {
    const int c = r / out_h, oy = r % out_h;
    const int8_t *x0 = x + ((size_t)c * in_h + 2 * oy) * in_w, *x1 = x0 + in_w;
    int8_t *yr = y + (size_t)r * out_w;
    for (int ox = 0; ox < out_w; ox++)
      yr[ox] = max8(max8(x0[2 * ox], x0[2 * ox + 1]), max8(x1[2 * ox], x1[2 * ox + 1]));
  }
}

void fv_maxpool2x2_s8_rows_scalar(const int8_t *x, fv_rows_view xv, int in_w, int8_t *y, fv_rows_view yv, int out_w, int c,
                                  int oy0, int oy1) {
  fv_maxpool2x2_s8_rows_with(fv_maxpool2x2_s8_scalar, x, xv, in_w, y, yv, out_w, c, oy0, oy1);
}
