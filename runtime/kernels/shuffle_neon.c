/* SpaceToDepth with block 2 on 4-byte elements (DeepFocus's input stage),
 * NEON (AArch64 and ARMv7): vld2q splits even and odd columns, as integers; other blocks, sizes and the tails: the reference.  Pure data
 * movement: the same bytes as fv_space_to_depth_ref. */
#include "ukernels.h"

#if defined(__ARM_NEON)
#include <arm_neon.h>

void fv_space_to_depth_neon(fv_shuffle_order order, int block, int c, int h, int w, size_t elem, const void *x, void *y) {
  if (block != 2 || elem != 4) {
    fv_space_to_depth_ref(order, block, c, h, w, elem, x, y);
    return;
  }

  const int oh = h / 2, ow = w / 2;
  const size_t plane = (size_t)oh * ow;
  for (int ic = 0; ic < c; ic++)
    for (int by = 0; by < 2; by++) {
      const size_t c0 = order == FV_SHUFFLE_DCR ? (size_t)(by * 2) * c + ic : (size_t)ic * 4 + by * 2;
      const size_t c1 = order == FV_SHUFFLE_DCR ? (size_t)(by * 2 + 1) * c + ic : c0 + 1;
      for (int oy = 0; oy < oh; oy++) {
        const uint32_t *xr = (const uint32_t *)x + ((size_t)ic * h + 2 * oy + by) * w;
        uint32_t *y0 = (uint32_t *)y + c0 * plane + (size_t)oy * ow, *y1 = (uint32_t *)y + c1 * plane + (size_t)oy * ow;
        int ox = 0;
      for (; ox + 4 <= ow; ox += 4) {
        const uint32x4x2_t v = vld2q_u32(xr + 2 * ox);  /* integer moves: no float semantics (ARMv7 too) */
        vst1q_u32(y0 + ox, v.val[0]);
        vst1q_u32(y1 + ox, v.val[1]);
      }
        for (; ox < ow; ox++) {
          y0[ox] = xr[2 * ox];
          y1[ox] = xr[2 * ox + 1];
        }
      }
    }
}

#else

void fv_space_to_depth_neon(fv_shuffle_order order, int block, int c, int h, int w, size_t elem, const void *x, void *y) {
  fv_space_to_depth_ref(order, block, c, h, w, elem, x, y);
}

#endif
