/* int8 nearest resize by exactly 2, portable C (fv_resize_nearest_ref when
 * every source index is i / 2): each output row pair reads one input row. */
#include <string.h>

#include "ukernels.h"

void fv_resize2x_s8_scalar(const int8_t *x, int in_h, int in_w, int8_t *y, int r0, int r1) {
  const int out_w = 2 * in_w;
  for (int r = r0; r < r1; r++) {
    int8_t *yr = y + (size_t)r * out_w;
    if (r > r0 && (r & 1)) {  /* the second row of a pair: a copy of the first */
      memcpy(yr, yr - out_w, (size_t)out_w);
      continue;
    }
    const int c = r / (2 * in_h), iy = (r % (2 * in_h)) / 2;
    const int8_t *xr = x + ((size_t)c * in_h + iy) * in_w;
    for (int ix = 0; ix < in_w; ix++) yr[2 * ix] = yr[2 * ix + 1] = xr[ix];
  }
}

void fv_resize2x_s8_rows_scalar(const int8_t *x, fv_rows_view xv, int in_w, int8_t *y, fv_rows_view yv, int c,
                                int oy0, int oy1) {
  fv_resize2x_s8_rows_with(fv_resize2x_s8_scalar, x, xv, in_w, y, yv, c, oy0, oy1);
}
