/* Requantization (Concat) and table lookup, NEON.  AArch64: the 256-entry
 * table in four 64-byte tbl registers (one TBL and three TBX per 16 bytes),
 * the requantization as a table built per call.  ARMv7 (no 64-byte TBL): the
 * 32-bit form of ukernels.h on 4 int32 lanes, lookups by the reference.
 * Bit-exact with fv_requantize_s8_ref / fv_lut_s8_ref. */
#include "ukernels.h"

#if defined(__ARM_NEON) && defined(__aarch64__)
#include <arm_neon.h>

void fv_lut_s8_neon(const int8_t table[256], const int8_t *x, int8_t *y, size_t n) {
  /* indexed by the raw byte u: 0..127 for q >= 0, 128..255 for q < 0 */
  const int8x16x4_t t0 = vld1q_s8_x4(table + 128), t1 = vld1q_s8_x4(table + 192);
  const int8x16x4_t t2 = vld1q_s8_x4(table), t3 = vld1q_s8_x4(table + 64);
  const uint8x16_t c64 = vdupq_n_u8(64);
  size_t i = 0;
  for (; i + 16 <= n; i += 16) {
    const uint8x16_t u = vreinterpretq_u8_s8(vld1q_s8(x + i));
    int8x16_t r = vqtbl4q_s8(t0, u);
    const uint8x16_t u1 = vsubq_u8(u, c64), u2 = vsubq_u8(u1, c64), u3 = vsubq_u8(u2, c64);
    r = vqtbx4q_s8(r, t1, u1);
    r = vqtbx4q_s8(r, t2, u2);
    r = vqtbx4q_s8(r, t3, u3);
    vst1q_s8(y + i, r);
  }
  if (i < n) fv_lut_s8_ref(table, x + i, y + i, n - i);
}

void fv_requantize_s8_neon(const int8_t *x, size_t n, int32_t in_zp, fv_requant rq, int32_t out_zp, int8_t *y) {
  int8_t t[256];
  for (int q = -128; q < 128; q++) t[q + 128] = fv_requantize_s8_entry(q, in_zp, rq, out_zp);
  fv_lut_s8_neon(t, x, y, n);
}

#elif defined(__ARM_NEON)
#include <arm_neon.h>

void fv_lut_s8_neon(const int8_t table[256], const int8_t *x, int8_t *y, size_t n) { fv_lut_s8_ref(table, x, y, n); }

static inline int32x4_t rq4(int32x4_t q, int32x4_t zpi, int32x4_t mh, int32x4_t ml, int32x4_t rnd, int32x4_t sh,
                            int32x4_t zpo) {
  const int32x4_t d = vsubq_s32(q, zpi);
  const int32x4_t v = vaddq_s32(vaddq_s32(vmulq_s32(d, mh), vshrq_n_s32(vmulq_s32(d, ml), 16)), rnd);
  return vaddq_s32(vshlq_s32(v, sh), zpo);  /* vshl by a negative count: arithmetic shift right */
}

void fv_requantize_s8_neon(const int8_t *x, size_t n, int32_t in_zp, fv_requant rq, int32_t out_zp, int8_t *y) {
  if (!fv_rq32_ok(rq.n)) {
    fv_requantize_s8_ref(x, n, in_zp, rq, out_zp, y);
    return;
  }
  const int32x4_t zpi = vdupq_n_s32(in_zp), mh = vdupq_n_s32(rq.m >> 16), ml = vdupq_n_s32(rq.m & 0xffff);
  const int32x4_t rnd = vdupq_n_s32(1 << (rq.n - 17)), sh = vdupq_n_s32(16 - rq.n), zpo = vdupq_n_s32(out_zp);
  size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    const int16x8_t q = vmovl_s8(vld1_s8(x + i));
    const int32x4_t r0 = rq4(vmovl_s16(vget_low_s16(q)), zpi, mh, ml, rnd, sh, zpo);
    const int32x4_t r1 = rq4(vmovl_s16(vget_high_s16(q)), zpi, mh, ml, rnd, sh, zpo);
    vst1_s8(y + i, vqmovn_s16(vcombine_s16(vqmovn_s32(r0), vqmovn_s32(r1))));  /* saturation: the clamp */
  }
  if (i < n) fv_requantize_s8_ref(x + i, n - i, in_zp, rq, out_zp, y + i);
}

#else

void fv_lut_s8_neon(const int8_t table[256], const int8_t *x, int8_t *y, size_t n) { fv_lut_s8_ref(table, x, y, n); }
void fv_requantize_s8_neon(const int8_t *x, size_t n, int32_t in_zp, fv_requant rq, int32_t out_zp, int8_t *y) {
  fv_requantize_s8_ref(x, n, in_zp, rq, out_zp, y);
}

#endif
