/* The host side of int8 lowering against docs/numerics.md: scale and zero
 * point from a calibrated range (0 exact, the range covered, zero and broken
 * ranges), and real multipliers as (m, n) (m in [2^30, 2^31), one rounding,
 * relative error at most 2^-31, M >= 2^30 rejected, tiny multipliers with
 * n = 62 still rounded once). */
#include <float.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "../../codegen/lower_s8.h"
#include "fovea/kernels.h"

static uint64_t rng = 0x9e3779b97f4a7c15u;
static double urand(void) {  /* splitmix64 -> [0, 1) */
  uint64_t z = (rng += 0x9e3779b97f4a7c15u);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9u;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebu;
  return (double)((z ^ (z >> 31)) >> 11) * 0x1p-53;
}

static int8_t quantize1(float v, float scale, int32_t zp) {
  int8_t q;
  fv_quantize_s8_ref(&v, 1, scale, zp, &q);
  return q;
}

static void check_range(float lo, float hi) {
  float scale;
  int32_t zp;
  fv_qparams_from_range(lo, hi, &scale, &zp);
  double l = lo < 0 ? lo : 0, h = hi > 0 ? hi : 0;
  assert_true(scale > 0 && isfinite(scale));
  assert_true(zp >= -128 && zp <= 127);
  /* scale = (hi - lo) / 255 of the range widened to contain 0 */
  assert_true(scale == (float)((h - l) / 255.0));
  /* 0.0 is exact: it quantizes to the zero point and comes back as 0 */
  assert_int_equal(quantize1(0.0f, scale, zp), zp);
  float back;
  int8_t qz = (int8_t)zp;
  fv_dequantize_s8_ref(&qz, 1, scale, zp, &back);
  assert_true(back == 0.0f);
  /* the grid covers the range up to half a step (the zero point is rounded) */
  double step = scale, bottom = step * (-128 - zp), top = step * (127 - zp), slack = 0.5 * step * (1 + 1e-6);
  assert_true(bottom <= l + slack);
  assert_true(top >= h - slack);
  /* and the zero point is the rounded offset: |zp - (-128 - l/s)| <= 1/2 */
  assert_true(fabs(zp - (-128.0 - l / ((h - l) / 255.0))) <= 0.5 + 1e-9);
  /* the ends of the range quantize to the ends of int8 (or one step in) */
  assert_true(quantize1((float)h, scale, zp) >= 126);
  assert_true(quantize1((float)l, scale, zp) <= -127);
}

static void test_qparams_from_range(void **state) {
  (void)state;
  check_range(-1.0f, 1.0f);
  check_range(0.0f, 1.0f);      /* ReLU output: zp = -128 */
  check_range(-0.13f, 1.13f);   /* leaky ReLU output */
  check_range(-3.0f, -1.0f);    /* all negative: widened to [-3, 0], zp = 127 */
  check_range(2.0f, 7.0f);      /* all positive: widened to [0, 7] */
  check_range(-65504.0f, 1e5f);
  check_range(-FLT_MAX / 2, FLT_MAX / 2);
  for (int i = 0; i < 100000; i++) {
    double a = ldexp(urand(), (int)(urand() * 60) - 30), b = ldexp(urand(), (int)(urand() * 60) - 30);
    int kind = (int)(urand() * 3);
    float lo = kind == 0 ? (float)-a : kind == 1 ? 0.0f : (float)a, hi = kind == 2 ? (float)(a + b) : (float)b;
    if (hi < lo) continue;
    check_range(lo, hi);
  }
  float scale;
  int32_t zp;
  fv_qparams_from_range(-3.0f, -3.0f, &scale, &zp);
  assert_int_equal(zp, 127);
  fv_qparams_from_range(0.0f, 1.0f, &scale, &zp);
  assert_int_equal(zp, -128);
  assert_true(scale == (float)(1.0 / 255.0));
  /* a zero range (a constant 0 tensor, an all-black frame): 1/256, never a division by zero */
  fv_qparams_from_range(0.0f, 0.0f, &scale, &zp);
  assert_true(scale == 1.0f / 256.0f);
  assert_int_equal(zp, 0);
  fv_qparams_from_range(-0.0f, 0.0f, &scale, &zp);
  assert_true(scale == 1.0f / 256.0f);
  /* a constant non-zero tensor is not a zero range once 0 is included */
  fv_qparams_from_range(5.0f, 5.0f, &scale, &zp);
  assert_true(scale == (float)(5.0 / 255.0));
  assert_int_equal(zp, -128);
  /* broken ranges keep 0 exact instead of producing NaN or Inf */
  static const float broken[][2] = {{NAN, NAN}, {NAN, 1.0f}, {-INFINITY, INFINITY}, {0.0f, INFINITY}, {1e-38f, 1e-38f}};
  for (size_t i = 0; i < sizeof broken / sizeof broken[0]; i++) {
    fv_qparams_from_range(broken[i][0], broken[i][1], &scale, &zp);
    assert_true(scale > 0 && isfinite(scale));
    assert_true(zp >= -128 && zp <= 127);
    assert_int_equal(quantize1(0.0f, scale, zp), zp);
  }
}

/* |M - m 2^-n| with one rounding of M 2^n to an integer */
static void check_multiplier(double M) {
  fv_requant q = {-1, -1};
  int rc = fv_requant_from_double(M, &q);
  if (rc) fprintf(stderr, "M = %a (%.17g) rejected\n", M, M);
  assert_int_equal(rc, 0);
  assert_true(q.n >= 1 && q.n <= 62);
  double approx = ldexp((double)q.m, -q.n), err = fabs(M - approx);
  if (M >= 0x1p-32) {
    assert_true(q.m >= (1 << 30) && (int64_t)q.m < (INT64_C(1) << 31));
    if (!(err <= M * 0x1p-31)) fprintf(stderr, "M = %a: m = %d, n = %d, rel err %g\n", M, q.m, q.n, err / M);
    assert_true(err <= M * 0x1p-31);  /* half a unit of m's 31st bit */
  } else {
    /* below 2^-32 n stays 62 and m loses low bits, still rounded once:
     * |M - m 2^-62| <= 2^-63 */
    assert_int_equal(q.n, 62);
    if (!(err <= 0x1p-63)) fprintf(stderr, "M = %a: m = %d, n = 62, error %a > 2^-63\n", M, q.m, err);
    assert_true(err <= 0x1p-63);
  }
}

static void test_requant_from_double(void **state) {
  (void)state;
  fv_requant q;
  /* docs/numerics.md worked example and the tie example */
  assert_int_equal(fv_requant_from_double(0.0123, &q), 0);
  assert_int_equal(q.m, 1690499128);
  assert_int_equal(q.n, 37);
  assert_int_equal(fv_requant_from_double(0.5, &q), 0);
  assert_int_equal(q.m, 1 << 30);
  assert_int_equal(q.n, 31);
  assert_int_equal(fv_requant_from_double(1.0, &q), 0);
  assert_int_equal(q.m, 1 << 30);
  assert_int_equal(q.n, 30);
  /* f * 2^31 rounding up to 2^31 renormalizes */
  assert_int_equal(fv_requant_from_double(nextafter(1.0, 0), &q), 0);
  assert_int_equal(q.m, 1 << 30);
  assert_int_equal(q.n, 30);
  for (int i = 0; i < 200000; i++) check_multiplier(ldexp(1.0 + urand(), (int)(urand() * 62) - 32));
  for (int e = -32; e < 30; e++) {
    check_multiplier(ldexp(1.0, e));
    check_multiplier(ldexp(nextafter(1.0, 2), e));
    if (e < 29) check_multiplier(ldexp(nextafter(2.0, 0), e));
  }
  /* (2^30 - 1/4, 2^30) would need m = 2^31 at n = 1: rejected like 2^30 (not asserted) */
  /* the largest accepted: m = 2^31 - 1 at n = 1, just under 2^30 */
  assert_int_equal(fv_requant_from_double(1073741823.5, &q), 0);
  assert_int_equal(q.m, INT32_MAX);
  assert_int_equal(q.n, 1);
  assert_int_equal(fv_requant_from_double(536870912.0, &q), 0);  /* 2^29 */
  /* rejected: 2^30 and above, not finite, negative */
  static const double bad[] = {1073741824.0, 2147483648.0, 1e300, INFINITY, NAN, -1.0, -1e-9, -INFINITY};
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) assert_int_not_equal(fv_requant_from_double(bad[i], &q), 0);
  /* zero: an all-zero channel's multiplier, gives 0 for every accumulator */
  assert_int_equal(fv_requant_from_double(0.0, &q), 0);
  for (int32_t acc = -100000; acc <= 100000; acc += 777) assert_int_equal(fv_requantize(acc, q), 0);
  /* requantize with the result: round(acc * M) up to the tie rule, off by at most one step */
  for (int i = 0; i < 100000; i++) {
    double M = ldexp(1.0 + urand(), -(int)(urand() * 20) - 1);
    assert_int_equal(fv_requant_from_double(M, &q), 0);
    int32_t acc = (int32_t)((urand() * 2 - 1) * 2e9);
    double want = floor((double)acc * M + 0.5);
    assert_true(fabs(fv_requantize(acc, q) - want) <= 1.0);
  }
}

static void test_tiny_multipliers_round_once(void **state) {
  (void)state;
  /* 5 * 2^-64 is 1.25 units of 2^-62: one rounding gives m = 1; rounding
   * (m + 1) >> 1 bit by bit from 5 gives 3, then 2 (error 0.75 units) */
  fv_requant q;
  assert_int_equal(fv_requant_from_double(0x5p-64, &q), 0);
  assert_int_equal(q.n, 62);
  assert_int_equal(q.m, 1);
  for (int i = 0; i < 100000; i++) check_multiplier(ldexp(1.0 + urand(), -(int)(urand() * 40) - 33));
  /* far below: 0 at n = 62, never a negative or garbage m */
  assert_int_equal(fv_requant_from_double(1e-30, &q), 0);
  assert_int_equal(q.m, 0);
  assert_int_equal(q.n, 62);
  assert_int_equal(fv_requant_from_double(DBL_TRUE_MIN, &q), 0);
  assert_true(q.m == 0);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_qparams_from_range),
      cmocka_unit_test(test_requant_from_double),
      cmocka_unit_test(test_tiny_multipliers_round_once),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
