#include <math.h>
#include <string.h>

#include "fovea/fp16.h"

static uint32_t bits_of(float x) {
  uint32_t u;
  memcpy(&u, &x, sizeof u);
  return u;
}

static float float_of(uint32_t u) {
  float x;
  memcpy(&x, &u, sizeof x);
  return x;
}

uint16_t fv_f16_from_f32(float x) {
  uint32_t u = bits_of(x), sign = (u >> 16) & 0x8000u, mag = u & 0x7fffffffu;
  if (mag > 0x7f800000u) return (uint16_t)(sign | 0x7e00u | ((mag >> 13) & 0x3ffu));  /* NaN */
  if (mag >= 0x477ff000u) return (uint16_t)(sign | 0x7c00u);  /* rounds past 65504: Inf */
  if (mag < 0x38800000u) {  /* below the smallest normal: a subnormal or zero */
    if (mag < 0x33000000u) return (uint16_t)sign;  /* under half the smallest subnormal */
    uint32_t exp = mag >> 23, mant = (mag & 0x7fffffu) | 0x800000u;
    uint32_t shift = 126 - exp;  /* 14 - (exp - 127) + 13 - 1 */
    uint32_t h = mant >> shift, rest = mant & ((1u << shift) - 1), half = 1u << (shift - 1);
    if (rest > half || (rest == half && (h & 1))) h++;
    return (uint16_t)(sign | h);
  }
  uint32_t h = ((mag - 0x38000000u) >> 13), rest = mag & 0x1fffu;
  if (rest > 0x1000u || (rest == 0x1000u && (h & 1))) h++;  /* may carry into the exponent: fine */
  return (uint16_t)(sign | h);
}

float fv_f32_from_f16(uint16_t h) {
  uint32_t sign = (uint32_t)(h & 0x8000u) << 16, exp = (h >> 10) & 31, mant = h & 0x3ffu;
  if (exp == 31) return float_of(sign | 0x7f800000u | (mant << 13));
  if (exp == 0) {
    if (!mant) return float_of(sign);
    float v = (float)mant * 0x1p-24f;  /* exact: a subnormal is mant * 2^-24 */
    return sign ? -v : v;
  }
  return float_of(sign | ((exp + 112) << 23) | (mant << 13));
}

size_t fv_round_f16_ref(float *x, size_t n) {
  size_t saturated = 0;
  for (size_t i = 0; i < n; i++) {
    float v = fv_f32_from_f16(fv_f16_from_f32(x[i]));
    if (isnan(v)) v = 0.0f;  /* NaN never enters fp16 storage */
    else if (isinf(v)) {  /* a finite value past 65504, or an Inf input */
      v = signbit(v) ? -FV_F16_MAX : FV_F16_MAX;
      saturated++;
    }
    x[i] = v;
  }
  return saturated;
}

void fv_f16_to_f32_ref(const uint16_t *x, size_t n, float *y) {
  size_t i = 0;
#if defined(__F16C__) && defined(__AVX__)
  for (; i + 8 <= n; i += 8) _mm256_storeu_ps(y + i, _mm256_cvtph_ps(_mm_loadu_si128((const __m128i *)(const void *)(x + i))));
#endif
  for (; i < n; i++) y[i] = fv_f16_widen(x[i]);
}

size_t fv_f32_to_f16_ref(const float *x, size_t n, uint16_t *y) {
  size_t saturated = 0, i = 0;
#if defined(__F16C__) && defined(__AVX__)
  /* 8 at a time, exactly fv_f16_narrow: clamp, NaN -> +0, then vcvtps2ph */
  const __m256 m = _mm256_set1_ps(FV_F16_MAX), mn = _mm256_set1_ps(-FV_F16_MAX), big = _mm256_set1_ps(65520.0f);
  for (; i + 8 <= n; i += 8) {
    __m256 v = _mm256_loadu_ps(x + i);
    const __m256 a = _mm256_andnot_ps(_mm256_set1_ps(-0.0f), v);
    saturated += (size_t)__builtin_popcount((unsigned)_mm256_movemask_ps(_mm256_cmp_ps(a, big, _CMP_GE_OQ)));
    v = _mm256_blendv_ps(v, m, _mm256_cmp_ps(v, m, _CMP_GT_OQ));
    v = _mm256_blendv_ps(v, mn, _mm256_cmp_ps(v, mn, _CMP_LT_OQ));
    v = _mm256_and_ps(v, _mm256_cmp_ps(v, v, _CMP_ORD_Q));
    _mm_storeu_si128((__m128i *)(void *)(y + i), _mm256_cvtps_ph(v, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC));
  }
#endif
  for (; i < n; i++) {
    const float a = fabsf(x[i]);
    saturated += a >= 65520.0f;  /* rounds past 65504 (Inf included), as fv_round_f16_ref counts */
    y[i] = fv_f16_narrow(x[i]);
  }
  return saturated;
}
