/* IEEE binary16 conversions against an independent model: every one of the
 * 65536 encodings decoded from its fields in double, and float -> binary16 as
 * a nearest-value search over that decoded table (ties to the even encoding,
 * overflow where the nearest would be 2^16), on every 97th float bit pattern
 * and on every rounding boundary (each midpoint between neighbours and the
 * floats next to it); then fv_round_f16_ref's saturation and its count.
 * Runs on the host and under qemu. */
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

#include "fovea/fp16.h"

static uint32_t bits(float x) {
  uint32_t u;
  memcpy(&u, &x, 4);
  return u;
}
static float from_bits(uint32_t u) {
  float x;
  memcpy(&x, &u, 4);
  return x;
}

/* value of a binary16 encoding from its fields: (-1)^s * 2^(e-15) * 1.f, or
 * 2^-14 * 0.f for e = 0; e = 31 is Inf or NaN */
static double decode(uint16_t h) {
  int s = h >> 15, e = (h >> 10) & 31, f = h & 1023;
  double v;
  if (e == 31) v = f ? NAN : INFINITY;
  else if (e == 0) v = ldexp((double)f, -24);
  else v = ldexp((double)(1024 + f), e - 25);
  return s ? -v : v;
}

/* The 31744 non-negative finite values, in increasing order (encodings
 * 0x0000..0x7bff are monotonic), plus 2^16, the value an overflowing
 * rounding would reach (its "encoding" 0x7c00, even, is Inf). */
static double table[0x7c01];

static void build_table(void) {
  for (int h = 0; h <= 0x7bff; h++) table[h] = decode((uint16_t)h);
  table[0x7c00] = 65536.0;
}

/* Nearest encoding of |x| >= 0 at or after index *k (the caller sweeps
 * increasing magnitudes, so *k only moves forward). */
static uint16_t nearest_from(double a, int *k) {
  if (a >= 65536.0) return 0x7c00;
  while (*k < 0x7c00 && table[*k + 1] <= a) (*k)++;
  int lo = *k;  /* table[lo] <= a < table[lo + 1] */
  if (table[lo] == a || lo == 0x7c00) return (uint16_t)lo;
  double dl = a - table[lo], dh = table[lo + 1] - a;  /* exact in double */
  if (dl < dh) return (uint16_t)lo;
  if (dh < dl) return (uint16_t)(lo + 1);
  return (uint16_t)(lo % 2 == 0 ? lo : lo + 1);  /* tie: the even encoding */
}

static uint16_t model_encode(float x, int *k) {
  uint16_t sign = signbit(x) ? 0x8000 : 0;
  double a = fabs((double)x);
  if (isnan(x)) return 0xffff;  /* checked separately */
  if (isinf(x)) return sign | 0x7c00;
  return sign | nearest_from(a, k);
}

static int mismatches;
static void expect_encode(float x, uint16_t want) {
  uint16_t got = fv_f16_from_f32(x);
  if (got != want && mismatches++ < 10)
    fprintf(stderr, "f16_from_f32(%a = 0x%08x): got 0x%04x, want 0x%04x\n", x, bits(x), got, want);
}

static void test_decode_all_65536(void **state) {
  (void)state;
  build_table();
  for (uint32_t h = 0; h < 65536; h++) {
    double want = decode((uint16_t)h);
    float got = fv_f32_from_f16((uint16_t)h);
    if (isnan(want)) {
      assert_true(isnan(got));
      assert_int_equal(!!signbit(got), h >> 15);
      /* the payload survives and the round trip keeps the encoding's sign and quietness */
      assert_int_equal((bits(got) >> 13) & 1023, h & 1023);
      continue;
    }
    assert_true((double)got == want);
    assert_int_equal(!!signbit(got), h >> 15);  /* -0 stays -0 */
    /* finite and infinite values round-trip exactly */
    assert_int_equal(fv_f16_from_f32(got), h);
  }
}

static void test_encode_sampled_floats(void **state) {
  (void)state;
  build_table();
  mismatches = 0;
  /* every 97th bit pattern, in two sweeps of increasing magnitude (positive
   * then negative patterns), so the table search only moves forward */
  for (int neg = 0; neg < 2; neg++) {
    int k = 0;
    uint64_t start = neg ? ((UINT64_C(0x80000000) + 96) / 97) * 97 : 0, end = neg ? UINT64_C(0x100000000) : UINT64_C(0x80000000);
    for (uint64_t u = start; u < end; u += 97) {
      float x = from_bits((uint32_t)u);
      if (isnan(x)) {
        uint16_t h = fv_f16_from_f32(x);
        if (((h >> 10) & 31) != 31 || !(h & 1023) || (h >> 15) != (uint16_t)(u >> 31)) {
          if (mismatches++ < 10) fprintf(stderr, "NaN 0x%08x -> 0x%04x, not a NaN of its sign\n", (uint32_t)u, h);
        }
        continue;
      }
      expect_encode(x, model_encode(x, &k));
    }
  }
  assert_int_equal(mismatches, 0);
}

static void test_encode_every_boundary(void **state) {
  (void)state;
  build_table();
  mismatches = 0;
  /* each finite value, the midpoint to the next (a tie when it is a float,
   * which it always is: 11 + 1 bits), and the floats either side of both */
  for (int sgn = 0; sgn < 2; sgn++) {
    int k = 0;
    for (int h = 0; h < 0x7c00; h++) {
      double v = table[h], mid = (table[h] + table[h + 1]) / 2;
      float cand[6] = {(float)v, nextafterf((float)v, INFINITY), (float)mid, nextafterf((float)mid, 0),
                       nextafterf((float)mid, INFINITY), nextafterf((float)table[h + 1], 0)};
      assert_true((double)(float)mid == mid);
      for (int c = 0; c < 6; c++) {
        float x = sgn ? -cand[c] : cand[c];
        int kk = k;
        expect_encode(x, model_encode(x, &kk));
      }
      k = h;
    }
  }
  assert_int_equal(mismatches, 0);
}

static void test_named_values(void **state) {
  (void)state;
  assert_int_equal(fv_f16_from_f32(0.0f), 0x0000);
  assert_int_equal(fv_f16_from_f32(-0.0f), 0x8000);
  assert_int_equal(fv_f16_from_f32(1.0f), 0x3c00);
  assert_int_equal(fv_f16_from_f32(-2.0f), 0xc000);
  assert_int_equal(fv_f16_from_f32(INFINITY), 0x7c00);
  assert_int_equal(fv_f16_from_f32(-INFINITY), 0xfc00);
  uint16_t n = fv_f16_from_f32(NAN);
  assert_true((n & 0x7c00) == 0x7c00 && (n & 0x3ff));
  assert_true(isnan(fv_f32_from_f16(n)));
  assert_true(isnan(fv_f32_from_f16(fv_f16_from_f32(-NAN))));
  assert_true(signbit(fv_f32_from_f16(fv_f16_from_f32(-NAN))));
  /* signalling-NaN pattern with a payload only in the low float bits: must stay NaN */
  assert_true(isnan(fv_f32_from_f16(fv_f16_from_f32(from_bits(0x7f800001u)))));
  /* the top of the range: 65504 is the largest; 65520 is the midpoint to 2^16
   * and ties to the even encoding, which is Inf; just below it rounds down */
  assert_int_equal(fv_f16_from_f32(65504.0f), 0x7bff);
  assert_int_equal(fv_f16_from_f32(65519.996f), 0x7bff);
  assert_int_equal(fv_f16_from_f32(nextafterf(65520.0f, 0)), 0x7bff);
  assert_int_equal(fv_f16_from_f32(65520.0f), 0x7c00);
  assert_int_equal(fv_f16_from_f32(-65520.0f), 0xfc00);
  assert_int_equal(fv_f16_from_f32(65536.0f), 0x7c00);
  assert_int_equal(fv_f16_from_f32(FLT_MAX), 0x7c00);
  assert_int_equal(fv_f16_from_f32(65472.0f), 0x7bfe);   /* exact: the step up there is 32 */
  assert_int_equal(fv_f16_from_f32(65488.0f), 0x7bfe);   /* tie between ...fe and ...ff: even */
  assert_int_equal(fv_f16_from_f32(65496.0f), 0x7bff);
  /* subnormals: 2^-24 the smallest, 2^-25 ties to 0, a bit above rounds up */
  assert_int_equal(fv_f16_from_f32(0x1p-24f), 0x0001);
  assert_int_equal(fv_f16_from_f32(0x1p-25f), 0x0000);
  assert_int_equal(fv_f16_from_f32(-0x1p-25f), 0x8000);
  assert_int_equal(fv_f16_from_f32(nextafterf(0x1p-25f, 1)), 0x0001);
  assert_int_equal(fv_f16_from_f32(0x3p-25f), 0x0002);  /* 1.5 * 2^-24 ties to 2 (even) */
  assert_int_equal(fv_f16_from_f32(0x5p-25f), 0x0002);  /* 2.5 * 2^-24 ties to 2 */
  assert_int_equal(fv_f16_from_f32(0x3ffp-24f), 0x03ff); /* the largest subnormal */
  assert_int_equal(fv_f16_from_f32(0x7ffp-25f), 0x0400); /* its midpoint to 2^-14 ties up to the normal */
  assert_int_equal(fv_f16_from_f32(0x1p-14f), 0x0400);
  assert_int_equal(fv_f16_from_f32(FLT_TRUE_MIN), 0x0000);  /* float subnormals are far below */
  assert_int_equal(fv_f16_from_f32(-FLT_MIN), 0x8000);
  assert_true(fv_f32_from_f16(0x0001) == 0x1p-24f);
  assert_true(fv_f32_from_f16(0x03ff) == 0x3ffp-24f);
  assert_true(fv_f32_from_f16(0x7bff) == 65504.0f);
  assert_true(fv_f32_from_f16(0xfbff) == -65504.0f);
  assert_true(isinf(fv_f32_from_f16(0x7c00)) && fv_f32_from_f16(0x7c00) > 0);
  assert_true(signbit(fv_f32_from_f16(0x8000)) && fv_f32_from_f16(0x8000) == 0.0f);
}

static void test_round_and_saturate(void **state) {
  (void)state;
  float x[] = {1.0f,     0.1f,     65504.0f, 65519.0f, 65520.0f, -65520.0f, 1e6f,     -1e30f,
               INFINITY, -INFINITY, NAN,     -0.0f,    1e-8f,    0x1p-25f,  3.14159f, FLT_MAX};
  enum { N = sizeof x / sizeof x[0] };
  float want[N];
  for (int i = 0; i < N; i++) want[i] = fv_f32_from_f16(fv_f16_from_f32(x[i]));
  size_t sat = fv_round_f16_ref(x, N);
  /* values past the binary16 range (rounding to Inf: 65520 and up, and the
   * infinities themselves) saturate to +-65504 and are counted; NaN becomes 0,
   * uncounted (docs/numerics.md, fp16) */
  assert_int_equal(sat, 7);  /* 65520, -65520, 1e6, -1e30, Inf, -Inf, FLT_MAX */
  assert_true(x[0] == 1.0f);
  assert_true(x[1] == want[1] && x[1] != 0.1f);
  assert_true(x[2] == 65504.0f && x[3] == 65504.0f);  /* 65519 rounds to 65504: not a saturation */
  assert_true(x[4] == 65504.0f && x[5] == -65504.0f && x[6] == 65504.0f && x[7] == -65504.0f);
  assert_true(x[8] == 65504.0f && x[9] == -65504.0f && x[15] == 65504.0f);
  assert_true(x[10] == 0.0f && !signbit(x[10]));  /* NaN -> +0: docs/numerics.md, NaN never enters fp16 storage */
  assert_true(x[11] == 0.0f && signbit(x[11]));
  assert_true(x[12] == 0.0f);         /* 1e-8 < 2^-25: flushes to +0 */
  assert_true(x[13] == 0.0f);         /* 2^-25 ties to 0 */
  assert_true(x[14] == want[14]);
  for (int i = 0; i < N; i++) assert_true(!isnan(x[i]) && fabsf(x[i]) <= FV_F16_MAX);
  /* idempotent: a second pass changes nothing and counts nothing */
  float y[N];
  memcpy(y, x, sizeof y);
  assert_int_equal(fv_round_f16_ref(y, N), 0);
  for (int i = 0; i < N; i++) assert_true(isnan(x[i]) ? isnan(y[i]) : memcmp(&x[i], &y[i], 4) == 0);
  assert_int_equal(fv_round_f16_ref(y, 0), 0);
}

/* fv_f16_widen / fv_f16_narrow (the conversion instructions where FV_F16_HW)
 * give the reference's bits: every encoding widened (quiet NaNs; a signalling
 * NaN may come back quieted), and narrowing every 61st float bit pattern plus
 * every rounding boundary equals fv_round_f16_ref's value. */
static uint16_t narrow_ref(float x) {
  fv_round_f16_ref(&x, 1);
  return fv_f16_from_f32(x);
}

static void expect_narrow(float x) {
  const uint16_t got = fv_f16_narrow(x), want = narrow_ref(x);
  if (got != want && mismatches++ < 10)
    fprintf(stderr, "fv_f16_narrow(%a = 0x%08x): got 0x%04x, want 0x%04x\n", x, bits(x), got, want);
}

static void test_widen_narrow_match_the_reference(void **state) {
  (void)state;
  build_table();
  mismatches = 0;
  for (uint32_t h = 0; h < 65536; h++) {
    const int snan = (h & 0x7c00) == 0x7c00 && (h & 0x3ff) && !(h & 0x200);
    const float got = fv_f16_widen((uint16_t)h), want = fv_f32_from_f16((uint16_t)h);
    if (snan ? !isnan(got) : bits(got) != bits(want)) {
      if (mismatches++ < 10) fprintf(stderr, "fv_f16_widen(0x%04x): 0x%08x, want 0x%08x\n", h, bits(got), bits(want));
    }
  }
  for (uint64_t u = 0; u < UINT64_C(0x100000000); u += 61) expect_narrow(from_bits((uint32_t)u));
  for (int h = 0; h < 0x7c00; h++) {
    const float mid = (float)((table[h] + table[h + 1]) / 2);
    const float cand[4] = {mid, nextafterf(mid, 0), nextafterf(mid, INFINITY), (float)table[h]};
    for (int c = 0; c < 4; c++) expect_narrow(cand[c]), expect_narrow(-cand[c]);
  }
  printf("binary16 conversions: %s\n", FV_F16_HW ? "instructions" : "portable C");
  assert_int_equal(mismatches, 0);
}

/* The array forms at the model's edges: values and the saturation count of
 * fv_round_f16_ref, odd lengths included. */
static void test_array_conversions(void **state) {
  (void)state;
  float x[] = {1.0f, 0.1f, 65504.0f, 65519.0f, 65520.0f, -65520.0f, 1e6f, -1e30f, INFINITY, -INFINITY, NAN, -0.0f, 1e-8f, 3.0f, -7.5e-6f};
  enum { N = sizeof x / sizeof x[0] };
  uint16_t h[N];
  float r[N], back[N];
  memcpy(r, x, sizeof r);
  assert_int_equal(fv_f32_to_f16_ref(x, N, h), fv_round_f16_ref(r, N));
  fv_f16_to_f32_ref(h, N, back);
  for (int i = 0; i < N; i++) assert_true(isnan(r[i]) ? isnan(back[i]) : bits(back[i]) == bits(r[i]));
  /* long runs (the 8-wide F16C path) against the one-value forms, every tail length */
  enum { M = 4099 };
  static float xs[M], ys[M];
  static uint16_t hs[M];
  size_t want_sat = 0;
  for (int i = 0; i < M; i++) {
    xs[i] = from_bits((uint32_t)i * 1048573u + 0x38000000u);  /* magnitudes around and past the binary16 range */
    want_sat += !isnan(xs[i]) && fabsf(xs[i]) >= 65520.0f;
  }
  for (int len = M - 9; len <= M; len++) {
    size_t want = 0;
    for (int i = 0; i < len; i++) want += !isnan(xs[i]) && fabsf(xs[i]) >= 65520.0f;
    assert_int_equal(fv_f32_to_f16_ref(xs, (size_t)len, hs), want);
    for (int i = 0; i < len; i++) assert_int_equal(hs[i], fv_f16_narrow(xs[i]));
    fv_f16_to_f32_ref(hs, (size_t)len, ys);
    for (int i = 0; i < len; i++) assert_true(bits(ys[i]) == bits(fv_f32_from_f16(hs[i])));
  }
  assert_true(want_sat > 0);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_decode_all_65536),       cmocka_unit_test(test_encode_sampled_floats),
      cmocka_unit_test(test_encode_every_boundary),  cmocka_unit_test(test_named_values),
      cmocka_unit_test(test_round_and_saturate),     cmocka_unit_test(test_widen_narrow_match_the_reference),
      cmocka_unit_test(test_array_conversions),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
