/* The fp16 operators over binary16 storage against their definition
 * (docs/numerics.md): the fp32 reference kernel on the widened values, then
 * fv_round_f16_ref (nearest even, saturating at +-65504).  Odd sizes, strides
 * 1 and 2, padding, broadcasting, values near 65504 (sums that saturate).
 * Runs on the host and under qemu. */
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
#include "fovea/kernels.h"

static uint32_t rng = 12345;
static float rnd_unit(void) {  /* [-1, 1) */
  rng = rng * 1664525u + 1013904223u;
  return (float)(rng >> 8) * 0x1p-23f - 1.0f;
}

/* n random binary16 values of magnitude up to scale, with a few specials */
static uint16_t *random_f16(size_t n, float scale, float **widened) {
  uint16_t *h = malloc(n * sizeof *h);
  float *f = malloc(n * sizeof *f);
  for (size_t i = 0; i < n; i++) {
    float v = rnd_unit() * scale;
    if (i % 17 == 3) v = 65504.0f * (i & 1 ? -1.0f : 1.0f);
    if (i % 29 == 5) v = -0.0f;
    if (i % 31 == 7) v = 0x1p-20f;  /* a subnormal */
    h[i] = fv_f16_narrow(v);
    f[i] = fv_f32_from_f16(h[i]);
  }
  *widened = f;
  return h;
}

/* want: fp32 results; rounds them and compares every element with got */
static void expect_rounded(float *want, const uint16_t *got, size_t n, const char *what) {
  fv_round_f16_ref(want, n);
  size_t bad = 0;
  for (size_t i = 0; i < n; i++) {
    const uint16_t w = fv_f16_from_f32(want[i]);
    const int both_nan = (w & 0x7fff) > 0x7c00 && (got[i] & 0x7fff) > 0x7c00;
    if (w != got[i] && !both_nan && bad++ < 3) fprintf(stderr, "%s: element %zu: got 0x%04x, want 0x%04x\n", what, i, got[i], w);
  }
  assert_int_equal(bad, 0);
}

static void test_unary(void **state) {
  (void)state;
  const fv_activation acts[] = {{FV_UNARY_ELU, 1.0f, 0}, {FV_UNARY_LOG, 0, 0}, {FV_UNARY_EXP, 0, 0},
                                {FV_UNARY_RELU, 0, 0}, {FV_UNARY_LEAKY_RELU, 0.1f, 0}, {FV_UNARY_SIGMOID, 0, 0},
                                {FV_UNARY_CLIP, -0.5f, 0.7f}, {FV_UNARY_POW, 2.0f, 0}};
  const size_t n = 1237;
  for (size_t a = 0; a < sizeof acts / sizeof acts[0]; a++) {
    float *xf;
    uint16_t *x = random_f16(n, a == 2 ? 12.0f : 300.0f, &xf), *y = malloc(n * 2);
    float *want = malloc(n * sizeof *want);
    fv_unary_f32_ref(acts[a], xf, want, n);
    fv_unary_f16_ref(acts[a], x, y, n);
    expect_rounded(want, y, n, "unary");
    free(x), free(xf), free(y), free(want);
  }
}

static void test_binary_broadcast(void **state) {
  (void)state;
  const int64_t yd[4] = {1, 5, 7, 13};
  const int64_t shapes[][4] = {{1, 5, 7, 13}, {1, 1, 1, 1}, {1, 5, 1, 1}, {1, 1, 7, 13}, {1, 5, 7, 1}};
  const fv_binary_op ops[] = {FV_BINARY_ADD, FV_BINARY_SUB, FV_BINARY_MUL, FV_BINARY_DIV, FV_BINARY_MAX, FV_BINARY_MIN};
  const size_t ny = 5 * 7 * 13;
  for (size_t o = 0; o < sizeof ops / sizeof ops[0]; o++)
    for (size_t s = 0; s < sizeof shapes / sizeof shapes[0]; s++) {
      const size_t nb = (size_t)(shapes[s][0] * shapes[s][1] * shapes[s][2] * shapes[s][3]);
      float *af, *bf;
      /* 40000 + 40000 saturates; products saturate too */
      uint16_t *a = random_f16(ny, 40000.0f, &af), *b = random_f16(nb, ops[o] == FV_BINARY_MUL ? 4.0f : 40000.0f, &bf);
      uint16_t *y = malloc(ny * 2);
      float *want = malloc(ny * sizeof *want);
      fv_binary_f32_ref(ops[o], af, yd, bf, shapes[s], want, yd);
      fv_binary_f16_ref(ops[o], a, yd, b, shapes[s], y, yd);
      expect_rounded(want, y, ny, "binary");
      free(a), free(af), free(b), free(bf), free(y), free(want);
    }
}

static void test_pool(void **state) {
  (void)state;
  const fv_pool2d_params ps[] = {
      {FV_POOL_MAX, 3, 9, 13, 4, 6, 2, 2, 2, 2, 0, 0, 0}, {FV_POOL_MAX, 5, 7, 11, 7, 11, 3, 3, 1, 1, 1, 1, 0},
      {FV_POOL_AVG, 3, 9, 13, 5, 7, 3, 3, 2, 2, 1, 1, 1}, {FV_POOL_AVG, 2, 8, 9, 8, 9, 3, 3, 1, 1, 1, 1, 0},
  };
  for (size_t i = 0; i < sizeof ps / sizeof ps[0]; i++) {
    const fv_pool2d_params *p = &ps[i];
    const size_t nx = (size_t)p->c * p->in_h * p->in_w, ny = (size_t)p->c * p->out_h * p->out_w;
    float *xf;
    uint16_t *x = random_f16(nx, 60000.0f, &xf), *y = malloc(ny * 2);
    float *want = malloc(ny * sizeof *want);
    fv_pool2d_f32_ref(p, xf, want);
    fv_pool2d_f16_ref(p, x, y);
    expect_rounded(want, y, ny, "pool");
    /* the row form over views: every band, from just its input rows (garbage around them), is those rows of y */
    uint16_t *xb = malloc(2 * (size_t)p->c * (p->in_h + 2) * p->in_w), *yb = malloc(2 * (size_t)p->c * (p->out_h + 2) * p->out_w);
    for (int y0 = 0; y0 < p->out_h; y0++)
      for (int y1 = y0 + 1; y1 <= p->out_h; y1++) {
        int lo = y0 * p->stride_h - p->pad_top, hi = (y1 - 1) * p->stride_h - p->pad_top + p->k_h;
        lo = lo < 0 ? 0 : lo, hi = hi > p->in_h ? p->in_h : hi;
        const fv_rows_view xv = {lo - 1, hi - lo + 2}, yv = {y0 - 1, y1 - y0 + 2};
        for (size_t k = 0; k < (size_t)p->c * xv.rows * p->in_w; k++) xb[k] = 0x7bff;  /* 65504 */
        for (int ch = 0; ch < p->c; ch++)
          memcpy(xb + ((size_t)ch * xv.rows + 1) * p->in_w, x + ((size_t)ch * p->in_h + lo) * p->in_w, 2 * (size_t)(hi - lo) * p->in_w);
        fv_pool2d_f16_rows_ref(p, xb, xv, yb, yv, y0, y1);
        for (int ch = 0; ch < p->c; ch++)
          assert_memory_equal(yb + ((size_t)ch * yv.rows + 1) * p->out_w, y + ((size_t)ch * p->out_h + y0) * p->out_w,
                              2 * (size_t)(y1 - y0) * p->out_w);
      }
    free(xb), free(yb);
    free(x), free(xf), free(y), free(want);
  }
}

static void test_resize(void **state) {
  (void)state;
  const fv_resize_params ps[] = {
      {FV_RESIZE_LINEAR, FV_COORD_HALF_PIXEL, FV_NEAREST_ROUND_PREFER_FLOOR, 3, 5, 7, 10, 14, 2.0f, 2.0f},
      {FV_RESIZE_LINEAR, FV_COORD_ALIGN_CORNERS, FV_NEAREST_ROUND_PREFER_FLOOR, 2, 6, 5, 13, 11, 13.0f / 6, 11.0f / 5},
      {FV_RESIZE_NEAREST, FV_COORD_ASYMMETRIC, FV_NEAREST_FLOOR, 3, 5, 7, 10, 14, 2.0f, 2.0f},
  };
  for (size_t i = 0; i < sizeof ps / sizeof ps[0]; i++) {
    const fv_resize_params *p = &ps[i];
    const size_t nx = (size_t)p->c * p->in_h * p->in_w, ny = (size_t)p->c * p->out_h * p->out_w;
    float *xf;
    uint16_t *x = random_f16(nx, 60000.0f, &xf), *y = malloc(ny * 2), *y2 = malloc(ny * 2);
    float *want = malloc(ny * sizeof *want);
    fv_resize_f32_ref(p, xf, want);
    fv_resize_f16_ref(p, x, y);
    expect_rounded(want, y, ny, "resize");
    if (p->mode == FV_RESIZE_NEAREST) {  /* the generated code's path: a copy of 2-byte elements */
      fv_resize_nearest_ref(p, 2, x, y2);
      assert_memory_equal(y, y2, ny * 2);
    }
    free(x), free(xf), free(y), free(y2), free(want);
  }
}

static void test_s8_conversions(void **state) {
  (void)state;
  const size_t n = 601;  /* past the 256-element chunk, odd tail */
  int8_t q[601], q2[601], q3[601];
  for (size_t i = 0; i < n; i++) q[i] = (int8_t)(i * 37 + 11);
  uint16_t h[601];
  float f[601];
  const float scale = 300.0f;  /* 127 * 300 * ... -> up to 76500: saturates */
  fv_dequantize_s8_f16_ref(q, n, scale, -3, h);
  fv_dequantize_s8_ref(q, n, scale, -3, f);
  expect_rounded(f, h, n, "dequantize to f16");
  fv_quantize_f16_s8_ref(h, n, 257.0f, 5, q2);
  fv_f16_to_f32_ref(h, n, f);
  fv_quantize_s8_ref(f, n, 257.0f, 5, q3);
  assert_memory_equal(q2, q3, n);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_unary), cmocka_unit_test(test_binary_broadcast), cmocka_unit_test(test_pool),
      cmocka_unit_test(test_resize), cmocka_unit_test(test_s8_conversions),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
