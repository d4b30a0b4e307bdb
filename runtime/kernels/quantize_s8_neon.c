/* The float boundary conversions, NEON on AArch64 (IEEE division, FRINTZ,
 * the exact half-away test, saturating narrowing after a clamp that makes it
 * exact).  ARMv7 NEON has no division and flushes subnormals: there these are
 * the reference.  Bit-exact with fv_quantize_s8_ref / fv_dequantize_s8_ref. */
#include "ukernels.h"

#if defined(__ARM_NEON) && defined(__aarch64__)
#include <arm_neon.h>

static inline int32x4_t quant4(float32x4_t x, float32x4_t scale, int32x4_t zp) {
  float32x4_t r = vdivq_f32(x, scale);
  r = vbslq_f32(vceqq_f32(x, x), r, vdupq_n_f32(0.0f));  /* NaN -> 0 */
  r = vminq_f32(vmaxq_f32(r, vdupq_n_f32(-512.0f)), vdupq_n_f32(512.0f));
  const float32x4_t t = vrndq_f32(r);
  const uint32x4_t up = vcgeq_f32(vabsq_f32(vsubq_f32(r, t)), vdupq_n_f32(0.5f));
  const float32x4_t one = vbslq_f32(vcltq_f32(r, vdupq_n_f32(0.0f)), vdupq_n_f32(-1.0f), vdupq_n_f32(1.0f));
  return vaddq_s32(vcvtq_s32_f32(vbslq_f32(up, vaddq_f32(t, one), t)), zp);
}

void fv_quantize_s8_neon(const float *x, size_t n, float scale, int32_t zp, int8_t *y) {
  const float32x4_t s = vdupq_n_f32(scale);
  const int32x4_t z = vdupq_n_s32(zp);
  size_t i = 0;
  for (; i + 16 <= n; i += 16) {
    const int16x8_t lo = vcombine_s16(vqmovn_s32(quant4(vld1q_f32(x + i), s, z)), vqmovn_s32(quant4(vld1q_f32(x + i + 4), s, z)));
    const int16x8_t hi = vcombine_s16(vqmovn_s32(quant4(vld1q_f32(x + i + 8), s, z)), vqmovn_s32(quant4(vld1q_f32(x + i + 12), s, z)));
    vst1q_s8(y + i, vcombine_s8(vqmovn_s16(lo), vqmovn_s16(hi)));
  }
  if (i < n) fv_quantize_s8_ref(x + i, n - i, scale, zp, y + i);
}

void fv_dequantize_s8_neon(const int8_t *x, size_t n, float scale, int32_t zp, float *y) {
  const float32x4_t s = vdupq_n_f32(scale);
  const int32x4_t z = vdupq_n_s32(zp);
  size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    const int16x8_t q = vmovl_s8(vld1_s8(x + i));
    vst1q_f32(y + i, vmulq_f32(s, vcvtq_f32_s32(vsubq_s32(vmovl_s16(vget_low_s16(q)), z))));
    vst1q_f32(y + i + 4, vmulq_f32(s, vcvtq_f32_s32(vsubq_s32(vmovl_s16(vget_high_s16(q)), z))));
  }
  if (i < n) fv_dequantize_s8_ref(x + i, n - i, scale, zp, y + i);
}

#else

void fv_quantize_s8_neon(const float *x, size_t n, float scale, int32_t zp, int8_t *y) { fv_quantize_s8_ref(x, n, scale, zp, y); }
void fv_dequantize_s8_neon(const int8_t *x, size_t n, float scale, int32_t zp, float *y) {
  fv_dequantize_s8_ref(x, n, scale, zp, y);
}

#endif
