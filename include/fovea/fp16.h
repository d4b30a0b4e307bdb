/* IEEE binary16 conversions, exact, for targets without native fp16. */
#ifndef FOVEA_FP16_H
#define FOVEA_FP16_H

#include <stddef.h>
#include <stdint.h>

#define FV_F16_MAX 65504.0f

/* Round to nearest, ties to even; overflow gives +-Inf, NaN stays NaN. */
uint16_t fv_f16_from_f32(float x);
float fv_f32_from_f16(uint16_t h);

/* x rounded to binary16 and back, saturated at +-65504 (+-Inf too), NaN -> 0.
 * Returns how many finite values had to saturate. */
size_t fv_round_f16_ref(float *x, size_t n);

/* Binary16 storage (fp16 tensors are uint16_t bit patterns, docs/numerics.md).
 * fv_f16_widen is fv_f32_from_f16 and fv_f16_narrow is fv_round_f16_ref of one
 * value (nearest even, saturating at +-65504, NaN -> +0), done by the
 * conversion instructions where the target has them (x86 F16C, AArch64 FCVT,
 * AArch32 with __fp16): the same bits, checked over every binary16 and a sweep
 * of floats in tests/runtime/test_fp16.c.  The one difference: hardware widens
 * a signalling NaN to a quiet one; Fovea never stores a NaN (narrowing gives +0). */
#if defined(__F16C__)
#include <immintrin.h>
#define FV_F16_HW 1
static inline float fv_f16_widen(uint16_t h) { return _cvtsh_ss(h); }
static inline uint16_t fv_f16_narrow_hw(float v) { return (uint16_t)_cvtss_sh(v, _MM_FROUND_TO_NEAREST_INT); }
#elif defined(__aarch64__) || (defined(__ARM_FP16_FORMAT_IEEE) && defined(__ARM_FP) && (__ARM_FP & 2))
#include <string.h>
#define FV_F16_HW 1
static inline float fv_f16_widen(uint16_t h) {
  __fp16 v;
  memcpy(&v, &h, sizeof v);
  return (float)v;
}
static inline uint16_t fv_f16_narrow_hw(float v) {
  __fp16 h = (__fp16)v;
  uint16_t u;
  memcpy(&u, &h, sizeof u);
  return u;
}
#else
#define FV_F16_HW 0
static inline float fv_f16_widen(uint16_t h) { return fv_f32_from_f16(h); }
static inline uint16_t fv_f16_narrow_hw(float v) { return fv_f16_from_f32(v); }
#endif

static inline uint16_t fv_f16_narrow(float v) {
  /* clamp first: rounding can only then reach 65504, never Inf; NaN -> +0, as fv_round_f16_ref */
  v = v > FV_F16_MAX ? FV_F16_MAX : v < -FV_F16_MAX ? -FV_F16_MAX : v == v ? v : 0.0f;
  return fv_f16_narrow_hw(v);
}

/* Whole arrays: the Convert nodes at precision changes and the model's edges. */
void fv_f16_to_f32_ref(const uint16_t *x, size_t n, float *y);
size_t fv_f32_to_f16_ref(const float *x, size_t n, uint16_t *y);  /* returns how many saturated */

#endif
