/* The graph-input clamp, NEON: compares and bit selects, no FMIN/FMAX (those
 * quiet a signalling NaN, and ARMv7 NEON flushes subnormals in arithmetic).
 * A compare of a flushed subnormal still says "inside the limit" and the
 * select copies the input's bits, so this is exact on ARMv7 as well as
 * AArch64.  Clamped lanes are counted by subtracting the all-ones masks,
 * drained to size_t every block so the 32-bit lanes never wrap. */
#include "ukernels.h"

#if defined(__ARM_NEON)
#include <arm_neon.h>

size_t fv_sanitize_f32_neon(const float *x, size_t n, float *y) {
  const float32x4_t lo = vdupq_n_f32(-FV_INPUT_LIMIT), hi = vdupq_n_f32(FV_INPUT_LIMIT);
  size_t i = 0, changed = 0;
  while (i + 8 <= n) {
    uint32x4_t count = vdupq_n_u32(0);
    const size_t end = n - i > ((size_t)1 << 20) ? i + ((size_t)1 << 20) : n;
    for (; i + 8 <= end; i += 8) {
      const float32x4_t a = vld1q_f32(x + i), b = vld1q_f32(x + i + 4);
      const uint32x4_t ah = vcgtq_f32(a, hi), al = vcltq_f32(a, lo), bh = vcgtq_f32(b, hi), bl = vcltq_f32(b, lo);
      vst1q_f32(y + i, vbslq_f32(ah, hi, vbslq_f32(al, lo, a)));
      vst1q_f32(y + i + 4, vbslq_f32(bh, hi, vbslq_f32(bl, lo, b)));
      count = vsubq_u32(count, vorrq_u32(ah, al));
      count = vsubq_u32(count, vorrq_u32(bh, bl));
    }
    uint32_t c[4];
    vst1q_u32(c, count);
    changed += (size_t)c[0] + c[1] + c[2] + c[3];
  }
  if (i < n) changed += fv_sanitize_f32_ref(x + i, n - i, y + i);
  return changed;
}

#else

size_t fv_sanitize_f32_neon(const float *x, size_t n, float *y) { return fv_sanitize_f32_ref(x, n, y); }

#endif
