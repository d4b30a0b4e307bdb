/* KernelApply int8, NEON (AArch64 and armv7): 8 output pixels per step, the
 * differences to the zero points in int16 (at most 255 in magnitude) and their
 * products accumulated in int32 (vmlal_s16: exact, so the order of the taps
 * does not matter), then the reference's requantization: the 64-bit product
 * (vmull_s32) and a rounding shift right by n (vrshlq_s64: + 2^(n-1), then an
 * arithmetic shift, ties toward +infinity as fv_requantize_clamp_s8).  The
 * lowering keeps |acc * M| below 2^31 - 2^8, so the narrowed value is exact.
 * Edge pixels: the reference's (fv_kernel_apply_s8_pixel). */
#include "kernel_apply.h"

#if defined(__ARM_NEON)
#include <arm_neon.h>

static inline int32x4_t requant4(int32x4_t acc, int32x2_t m, int64x2_t shift) {
  const int64x2_t lo = vrshlq_s64(vmull_s32(vget_low_s32(acc), m), shift);
  const int64x2_t hi = vrshlq_s64(vmull_s32(vget_high_s32(acc), m), shift);
  return vcombine_s32(vmovn_s64(lo), vmovn_s64(hi));
}

/* Output row oy of channel c, pixels [r, w - r) in steps of 8 where they fit. */
static int vector_row(const fv_kernel_apply_params *p, const fv_mul_s8_params *q, const int8_t *x, fv_rows_view xv,
                      const int8_t *w, fv_rows_view wv, int8_t *yrow, int c, int oy) {
  const int k = p->k, r = (k - 1) / 2, taps = k * k;
  const size_t wplane = (size_t)wv.rows * p->w;
  const int8_t *xrow[FV_KERNEL_APPLY_MAX_K];
  fv_kernel_apply_x_rows(p, x, xv, c, oy, xrow);
  const int8_t *wrow = w + (size_t)(oy - wv.row0) * p->w;
  const int16x8_t zx = vdupq_n_s16((int16_t)q->a_zp), zw = vdupq_n_s16((int16_t)q->b_zp);
  const int32x4_t zo = vdupq_n_s32(q->out_zp), lo = vdupq_n_s32(q->out_min), hi = vdupq_n_s32(q->out_max);
  const int32x2_t m = vdup_n_s32(q->rq.m);
  const int64x2_t shift = vdupq_n_s64(-(int64_t)q->rq.n);
  int ox = r;
  for (; ox + 8 <= p->w - r; ox += 8) {
    int32x4_t a0 = vdupq_n_s32(0), a1 = vdupq_n_s32(0);
    for (int j = 0; j < taps; j++) {
      const int16x8_t wj = vsubq_s16(vmovl_s8(vld1_s8(wrow + (size_t)j * wplane + ox)), zw);
      const int16x8_t xj = vsubq_s16(vmovl_s8(vld1_s8(xrow[j / k] + ox + j % k - r)), zx);
      a0 = vmlal_s16(a0, vget_low_s16(wj), vget_low_s16(xj));
      a1 = vmlal_s16(a1, vget_high_s16(wj), vget_high_s16(xj));
    }
    const int32x4_t v0 = vminq_s32(vmaxq_s32(vaddq_s32(requant4(a0, m, shift), zo), lo), hi);
    const int32x4_t v1 = vminq_s32(vmaxq_s32(vaddq_s32(requant4(a1, m, shift), zo), lo), hi);
    vst1_s8(yrow + ox, vqmovn_s16(vcombine_s16(vqmovn_s32(v0), vqmovn_s32(v1))));  /* exact: clamped */
  }
  return ox;
}

#endif

void fv_kernel_apply_s8_rows_neon(const fv_kernel_apply_params *p, const fv_mul_s8_params *q, const int8_t *x,
                                  fv_rows_view xv, const int8_t *w, fv_rows_view wv, int8_t *y, fv_rows_view yv, int oy0,
                                  int oy1) {
#if defined(__ARM_NEON)
  fv_kernel_apply_s8_rows_with(vector_row, p, q, x, xv, w, wv, y, yv, oy0, oy1);
#else  /* built without the ISA: the reference */
  fv_kernel_apply_s8_rows_ref(p, q, x, xv, w, wv, y, yv, oy0, oy1);
#endif
}
