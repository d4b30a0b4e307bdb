/* int8 nearest resize by 2, NEON (AArch64 and ARMv7): VST2 of a vector with
 * itself doubles 16 columns; the second row of each pair is stored from the
 * same registers.  Bit-exact with fv_resize_nearest_ref. */
#include "ukernels.h"

#if defined(__ARM_NEON)
#include <arm_neon.h>

void fv_resize2x_s8_neon(const int8_t *x, int in_h, int in_w, int8_t *y, int r0, int r1) {
  const int out_w = 2 * in_w;
  for (int r = r0; r < r1; r++) {
    int8_t *yr = y + (size_t)r * out_w;
    const int pair = !(r & 1) && r + 1 < r1;  /* rows r and r + 1 read the same input row */
    const int c = r / (2 * in_h), iy = (r % (2 * in_h)) / 2;
    const int8_t *xr = x + ((size_t)c * in_h + iy) * in_w;
    int ix = 0;
    for (; ix + 16 <= in_w; ix += 16) {
      const int8x16_t v = vld1q_s8(xr + ix);
      const int8x16x2_t d = {{v, v}};
      vst2q_s8(yr + 2 * ix, d);
      if (pair) vst2q_s8(yr + out_w + 2 * ix, d);
    }
    for (; ix < in_w; ix++) {
      yr[2 * ix] = yr[2 * ix + 1] = xr[ix];
      if (pair) yr[out_w + 2 * ix] = yr[out_w + 2 * ix + 1] = xr[ix];
    }
    r += pair;
  }
}

#else

void fv_resize2x_s8_neon(const int8_t *x, int in_h, int in_w, int8_t *y, int r0, int r1) {
  fv_resize2x_s8_scalar(x, in_h, in_w, y, r0, r1);
}

#endif

void fv_resize2x_s8_rows_neon(const int8_t *x, fv_rows_view xv, int in_w, int8_t *y, fv_rows_view yv, int c,
                              int oy0, int oy1) {
  fv_resize2x_s8_rows_with(fv_resize2x_s8_neon, x, xv, in_w, y, yv, c, oy0, oy1);
}
