/* int8 max pooling 2x2 / 2, NEON (AArch64 and ARMv7): VLD2 splits even and
 * odd columns, three VMAX give 16 outputs.  Bit-exact with fv_pool2d_s8_ref. */
#include "ukernels.h"

#if defined(__ARM_NEON)
#include <arm_neon.h>

void fv_maxpool2x2_s8_neon(const int8_t *x, int in_h, int in_w, int8_t *y, int out_h, int out_w, int r0, int r1) {
  for (int r = r0; r < r1; r++) {
    const int c = r / out_h, oy = r % out_h;
    const int8_t *x0 = x + ((size_t)c * in_h + 2 * oy) * in_w, *x1 = x0 + in_w;
    int8_t *yr = y + (size_t)r * out_w;
    int ox = 0;
    for (; ox + 16 <= out_w; ox += 16) {
      const int8x16x2_t a = vld2q_s8(x0 + 2 * ox), b = vld2q_s8(x1 + 2 * ox);
      vst1q_s8(yr + ox, vmaxq_s8(vmaxq_s8(a.val[0], a.val[1]), vmaxq_s8(b.val[0], b.val[1])));
    }
    for (; ox < out_w; ox++) {
      const int8_t u = x0[2 * ox] > x0[2 * ox + 1] ? x0[2 * ox] : x0[2 * ox + 1];
      const int8_t v = x1[2 * ox] > x1[2 * ox + 1] ? x1[2 * ox] : x1[2 * ox + 1];
      yr[ox] = u > v ? u : v;
    }
  }
}

#else

void fv_maxpool2x2_s8_neon(const int8_t *x, int in_h, int in_w, int8_t *y, int out_h, int out_w, int r0, int r1) {
  fv_maxpool2x2_s8_scalar(x, in_h, in_w, y, out_h, out_w, r0, r1);
}

#endif

void fv_maxpool2x2_s8_rows_neon(const int8_t *x, fv_rows_view xv, int in_w, int8_t *y, fv_rows_view yv, int out_w, int c,
                                int oy0, int oy1) {
  fv_maxpool2x2_s8_rows_with(fv_maxpool2x2_s8_neon, x, xv, in_w, y, yv, out_w, c, oy0, oy1);
}
