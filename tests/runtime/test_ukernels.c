/* The optimized elementwise and data-movement kernels (runtime/kernels/ukernels.h)
 * against the reference kernels, every variant compiled in (the portable one:
 * ref or scalar, ukernels.h; avx2, avx512, neon; a variant whose ISA is
 * missing runs the portable code): int8
 * bit for bit, float bit for bit (NaN payloads and signed zeros included).
 * Random shapes with odd widths and vector tails, extreme values (the full
 * int8 range against extreme zero points, multipliers near 2^31, NaN, Inf,
 * halves, subnormals, the input limit), work split in random bands.  Runs on the host and under
 * qemu (a76, a53, armv7). */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cmocka.h>

#include "../../runtime/kernels/kernel_apply.h"
#include "../../runtime/kernels/ukernels.h"

static uint32_t rng_state = 0x9e3779b9u;
static uint32_t rnd32(void) {
  rng_state ^= rng_state << 13;
  rng_state ^= rng_state >> 17;
  rng_state ^= rng_state << 5;
  return rng_state;
}
static int32_t rnd_range(int32_t lo, int32_t hi) { return lo + (int32_t)(rnd32() % (uint32_t)(hi - lo + 1)); }
static int8_t rnd_s8(void) { return (int8_t)(int32_t)(rnd32() % 256u - 128u); }
static void *xmalloc(size_t n) {
  void *p = malloc(n ? n : 1);
  assert_non_null(p);
  return p;
}

#define NV 4
static const char *const vname[NV] = {"portable", "avx2", "avx512", "neon"};

/* lengths: empty, below one vector, around every vector width, long with tails */
static size_t rnd_len(int i) {
  static const size_t fixed[] = {0, 1, 3, 7, 8, 15, 16, 17, 31, 32, 33, 63, 64, 65, 127, 128, 129, 255, 256, 257, 1000, 4099};
  if (i < (int)(sizeof fixed / sizeof fixed[0])) return fixed[i];
  return (size_t)rnd_range(1, 5000);
}

static void check_s8(const int8_t *got, const int8_t *want, size_t n, const char *what, int v) {
  for (size_t i = 0; i < n; i++)
    if (got[i] != want[i]) {
      print_error("%s %s: element %zu of %zu: got %d, want %d\n", what, vname[v], i, n, got[i], want[i]);
      fail();
    }
}

static void check_f32(const float *got, const float *want, size_t n, const char *what, int v) {
  for (size_t i = 0; i < n; i++) {
    uint32_t a, b;
    memcpy(&a, &got[i], 4);
    memcpy(&b, &want[i], 4);
    if (a != b) {
      print_error("%s %s: element %zu of %zu: got %.9g (0x%08x), want %.9g (0x%08x)\n", what, vname[v], i, n, got[i], a,
                  want[i], b);
      fail();
    }
  }
}

static void fill_s8(int8_t *x, size_t n, int mode) {
  for (size_t i = 0; i < n; i++) x[i] = mode == 1 ? (int8_t)(rnd32() & 1 ? 127 : -128) : mode == 2 ? (int8_t)(i - 128) : rnd_s8();
}

static fv_requant rnd_rq(int wide) {
  /* wide: n down to 1 (M up to 2^30), where the reference keeps the requantized
   * value in 64 bits (fv_requantize_clamp_s8) and the kernels fall back to its table */
  fv_requant q = {(int32_t)(((uint32_t)1 << 30) + (rnd32() % ((uint32_t)1 << 30))), wide ? rnd_range(1, 62) : rnd_range(17, 40)};
  if (rnd32() % 8 == 0) q.m = (int32_t)(((uint32_t)1 << 31) - 1);
  if (rnd32() % 8 == 0) q.m = 1 << 30;
  return q;
}

/* --- requantize and lookup -------------------------------------------------- */

typedef void (*requant_fn)(const int8_t *, size_t, int32_t, fv_requant, int32_t, int8_t *);
static const requant_fn requant_fns[NV] = {fv_requantize_s8_ref, fv_requantize_s8_avx2, fv_requantize_s8_avx512,
                                           fv_requantize_s8_neon};
typedef void (*lut_fn)(const int8_t *, const int8_t *, int8_t *, size_t);
static const lut_fn lut_fns[NV] = {fv_lut_s8_ref, fv_lut_s8_avx2, fv_lut_s8_avx512, fv_lut_s8_neon};

static void test_requantize(void **state) {
  (void)state;
  for (int it = 0; it < 300; it++) {
    const size_t n = it < 40 ? (it % 2 ? 256 : rnd_len(it / 2)) : rnd_len(it);
    int8_t *x = xmalloc(n + 1), *want = xmalloc(n + 1), *got = xmalloc(n + 1);
    fill_s8(x, n, n == 256 ? 2 : it % 5 == 0);
    const int32_t in_zp = it % 7 == 0 ? (it % 2 ? 127 : -128) : rnd_s8(), out_zp = it % 11 == 0 ? -128 : rnd_s8();
    const fv_requant rq = rnd_rq(it % 3 == 0);
    fv_requantize_s8_ref(x, n, in_zp, rq, out_zp, want);
    for (int v = 0; v < NV; v++) {
      memset(got, 0x5a, n + 1);
      requant_fns[v](x, n, in_zp, rq, out_zp, got);
      check_s8(got, want, n, "requantize", v);
      assert_int_equal(got[n], 0x5a);  /* nothing written past the end */
    }
    free(x), free(want), free(got);
  }
}

static void test_lut(void **state) {
  (void)state;
  for (int it = 0; it < 200; it++) {
    const size_t n = it == 0 ? 256 : rnd_len(it);
    int8_t table[256], *x = xmalloc(n + 1), *want = xmalloc(n + 1), *got = xmalloc(n + 1);
    for (int i = 0; i < 256; i++) table[i] = rnd_s8();
    fill_s8(x, n, it == 0 ? 2 : 0);
    fv_lut_s8_ref(table, x, want, n);
    for (int v = 0; v < NV; v++) {
      memset(got, 0x5a, n + 1);
      lut_fns[v](table, x, got, n);
      check_s8(got, want, n, "lut", v);
      assert_int_equal(got[n], 0x5a);
    }
    free(x), free(want), free(got);
  }
}

/* --- add ---------------------------------------------------------------------- */

typedef void (*add_fn)(const fv_add_s8_params *, const int8_t *, int, const int8_t *, int, int8_t *, size_t);
static const add_fn add_fns[NV] = {fv_add_s8_scalar, fv_add_s8_avx2, fv_add_s8_avx512, fv_add_s8_neon};

static int32_t rnd_k(int extreme) {
  if (extreme) return rnd32() & 1 ? INT32_MAX : INT32_MIN;
  int32_t m = (int32_t)(((uint32_t)1 << 29) + rnd32() % (((uint32_t)1 << 31) - ((uint32_t)1 << 29)));
  return rnd32() & 1 ? m : -m;
}

static void test_add(void **state) {
  (void)state;
  for (int it = 0; it < 400; it++) {
    const size_t n = rnd_len(it % 200);
    const int a_step = it % 4 != 1, b_step = it % 4 != 2;
    const int extreme = it % 9 == 0;
    fv_add_s8_params p = {extreme ? 127 : rnd_s8(), extreme ? -128 : rnd_s8(), rnd_s8(), rnd_k(extreme), rnd_k(extreme),
                          it % 10 == 3 ? rnd_range(1, 62) : rnd_range(17, 40), -128, 127};
    if (it % 5 == 4) p.out_min = rnd_range(-128, 0), p.out_max = rnd_range(p.out_min, 127);
    /* the reference's int32 cast of the shifted sum is exact only while the sum fits */
    if (p.n < 24) {
      p.ka /= 1 << (24 - p.n);
      p.kb /= 1 << (24 - p.n);
    }
    int8_t *a = xmalloc(n + 1), *b = xmalloc(n + 1), *want = xmalloc(n + 1), *got = xmalloc(n + 1);
    fill_s8(a, n, extreme), fill_s8(b, n, extreme);
    const int64_t yd[4] = {1, 1, 1, (int64_t)n}, one[4] = {1, 1, 1, 1};
    if (n == 0) {
      free(a), free(b), free(want), free(got);
      continue;
    }
    fv_add_s8_ref(&p, a, a_step ? yd : one, b, b_step ? yd : one, want, yd);
    for (int v = 0; v < NV; v++) {
      memset(got, 0x5a, n + 1);
      add_fns[v](&p, a, a_step, b, b_step, got, n);
      check_s8(got, want, n, "add", v);
      assert_int_equal(got[n], 0x5a);
    }
    free(a), free(b), free(want), free(got);
  }
}

/* --- quantize / dequantize ------------------------------------------------------ */

typedef void (*quant_fn)(const float *, size_t, float, int32_t, int8_t *);
static const quant_fn quant_fns[NV] = {fv_quantize_s8_ref, fv_quantize_s8_avx2, fv_quantize_s8_avx512, fv_quantize_s8_neon};
typedef void (*dequant_fn)(const int8_t *, size_t, float, int32_t, float *);
static const dequant_fn dequant_fns[NV] = {fv_dequantize_s8_ref, fv_dequantize_s8_avx2, fv_dequantize_s8_avx512,
                                           fv_dequantize_s8_neon};

static float rnd_float(float scale) {
  switch (rnd32() % 12) {
  case 0: return NAN;
  case 1: return rnd32() & 1 ? INFINITY : -INFINITY;
  case 2: return (float)rnd_range(-300, 300) * scale + (rnd32() & 1 ? 0.5f : -0.5f) * scale;  /* near halves */
  case 3: return (rnd32() & 1 ? 1.0f : -1.0f) * 1e30f;
  case 4: return rnd32() & 1 ? 0.0f : -0.0f;
  case 5: return (float)(rnd32() % 1000) * 1e-42f;  /* subnormal */
  case 6: { uint32_t u = rnd32(); float f; memcpy(&f, &u, 4); return f; }  /* any bits */
  default: return ((float)rnd32() / 4294967296.0f - 0.5f) * 400.0f * scale;
  }
}

static void test_quantize(void **state) {
  (void)state;
  static const float scales[] = {1.0f / 256, 0.0934273824f, 0.00392156886f, 1e-6f, 3.5f, 1e-30f};
  for (int it = 0; it < 300; it++) {
    const size_t n = rnd_len(it % 150);
    const float scale = it % 4 ? scales[it % 6] : (float)rnd_range(1, 1 << 20) * 1e-5f;
    const int32_t zp = it % 7 == 0 ? (it % 2 ? 127 : -128) : rnd_s8();
    float *x = xmalloc(4 * n + 4), *d_want = xmalloc(4 * n + 4), *d_got = xmalloc(4 * n + 4);
    int8_t *want = xmalloc(n + 1), *got = xmalloc(n + 1), *q = xmalloc(n + 1);
    for (size_t i = 0; i < n; i++) x[i] = rnd_float(scale);
    fv_quantize_s8_ref(x, n, scale, zp, want);
    fill_s8(q, n, it % 5 == 0);
    fv_dequantize_s8_ref(q, n, scale, zp, d_want);
    for (int v = 0; v < NV; v++) {
      memset(got, 0x5a, n + 1);
      quant_fns[v](x, n, scale, zp, got);
      check_s8(got, want, n, "quantize", v);
      assert_int_equal(got[n], 0x5a);
      memset(d_got, 0x5a, 4 * n + 4);
      dequant_fns[v](q, n, scale, zp, d_got);
      check_f32(d_got, d_want, n, "dequantize", v);
      assert_int_equal(((unsigned char *)d_got)[4 * n], 0x5a);
    }
    free(x), free(d_want), free(d_got), free(want), free(got), free(q);
  }
}

/* --- max pooling and resize ---------------------------------------------------- */

typedef void (*pool_fn)(const int8_t *, int, int, int8_t *, int, int, int, int);
static const pool_fn pool_fns[NV] = {fv_maxpool2x2_s8_scalar, fv_maxpool2x2_s8_avx2, fv_maxpool2x2_s8_avx512,
                                     fv_maxpool2x2_s8_neon};
typedef void (*resize_fn)(const int8_t *, int, int, int8_t *, int, int);
static const resize_fn resize_fns[NV] = {fv_resize2x_s8_scalar, fv_resize2x_s8_avx2, fv_resize2x_s8_avx512,
                                         fv_resize2x_s8_neon};

/* runs fn over [0, rows) in 1-3 random bands */
static void bands(int rows, int *cut) {
  cut[0] = 0, cut[3] = rows;
  cut[1] = rows ? rnd_range(0, rows) : 0;
  cut[2] = rows ? rnd_range(cut[1], rows) : 0;
}

static void test_maxpool(void **state) {
  (void)state;
  for (int it = 0; it < 200; it++) {
    const int c = rnd_range(1, 5), in_h = rnd_range(2, 13), in_w = it < 20 ? 2 * it + (it & 1) + 2 : rnd_range(2, 300);
    const int out_h = in_h / 2, out_w = in_w / 2;
    const fv_pool2d_params p = {FV_POOL_MAX, c, in_h, in_w, out_h, out_w, 2, 2, 2, 2, 0, 0, 0};
    const size_t nx = (size_t)c * in_h * in_w, ny = (size_t)c * out_h * out_w;
    int8_t *x = xmalloc(nx), *want = xmalloc(ny + 1), *got = xmalloc(ny + 1);
    fill_s8(x, nx, it % 6 == 0);
    fv_pool2d_s8_ref(&p, rnd_s8(), NULL, 0, x, want);
    for (int v = 0; v < NV; v++) {
      memset(got, 0x5a, ny + 1);
      int cut[4];
      bands(c * out_h, cut);
      for (int k = 0; k < 3; k++) pool_fns[v](x, in_h, in_w, got, out_h, out_w, cut[k], cut[k + 1]);
      check_s8(got, want, ny, "maxpool2x2", v);
      assert_int_equal(got[ny], 0x5a);
    }
    free(x), free(want), free(got);
  }
}

/* The general max pooling: windows 1-5 (3x3 / 1 / pad 1 and 2x2 / 2 often),
 * strides 1-4, padding up to the window (windows wholly in the padding too),
 * either output rounding, widths around every vector width and past a chunk
 * (FV_MAXPOOL_S8_SPAN), 1-67 channels, the int8 extremes, random bands; and
 * a window wider than a chunk (the direct loop). */
typedef void (*maxpool_fn)(const fv_pool2d_params *, const int8_t *, int8_t *, int, int);
static const maxpool_fn maxpool_fns[NV] = {fv_maxpool_s8_scalar, fv_maxpool_s8_avx2, fv_maxpool_s8_avx512, fv_maxpool_s8_neon};

static int pool_out(int in, int k, int s, int pad0, int pad1, int ceil_mode) {
  const int span = in + pad0 + pad1 - k;
  return (ceil_mode ? (span + s - 1) / s : span / s) + 1;
}

static void test_maxpool_any(void **state) {
  (void)state;
  static const int widths[] = {1, 2, 3, 15, 16, 17, 31, 32, 33, 63, 64, 65, 66, 127, 128, 129, 2047, 2048, 2049, 4500};
  const int nw = (int)(sizeof widths / sizeof widths[0]);
  for (int it = 0; it < 400; it++) {
    const int shape = it % 4;  /* 0: 3x3 / 1 / pad 1, 1: 2x2 / 2, 2-3: random */
    const int kh = shape == 0 ? 3 : shape == 1 ? 2 : rnd_range(1, 5), kw = shape == 0 ? 3 : shape == 1 ? 2 : rnd_range(1, 5);
    const int sh = shape == 0 ? 1 : shape == 1 ? 2 : rnd_range(1, 4), sw = shape == 0 ? 1 : shape == 1 ? 2 : rnd_range(1, 4);
    const int pt = shape == 0 ? 1 : rnd_range(0, kh), pl = shape == 0 ? 1 : rnd_range(0, kw);
    const int pb = shape == 0 ? 1 : rnd_range(0, kh), pr = shape == 0 ? 1 : rnd_range(0, kw);
    const int c = it % 25 == 0 ? rnd_range(33, 67) : rnd_range(1, 4);
    const int in_h = rnd_range(1, 9) + kh, in_w = (it < 2 * nw ? widths[it / 2] : rnd_range(1, 300)) + (it & 1) * kw;
    const int ceil_mode = rnd32() % 4 == 0;
    const int out_h = pool_out(in_h, kh, sh, pt, pb, ceil_mode), out_w = pool_out(in_w, kw, sw, pl, pr, ceil_mode);
    const fv_pool2d_params p = {FV_POOL_MAX, c, in_h, in_w, out_h, out_w, kh, kw, sh, sw, pt, pl, 0};
    const size_t nx = (size_t)c * in_h * in_w, ny = (size_t)c * out_h * out_w;
    int8_t *x = xmalloc(nx), *want = xmalloc(ny + 1), *got = xmalloc(ny + 1);
    fill_s8(x, nx, it % 3);
    fv_pool2d_s8_ref(&p, rnd_s8(), NULL, 0, x, want);
    for (int v = 0; v < NV; v++) {
      memset(got, 0x5a, ny + 1);
      int cut[4];
      bands(c * out_h, cut);
      for (int k = 0; k < 3; k++) maxpool_fns[v](&p, x, got, cut[k], cut[k + 1]);
      check_s8(got, want, ny, "maxpool", v);
      assert_int_equal(got[ny], 0x5a);
    }
    free(x), free(want), free(got);
  }
  /* wider than a chunk: 2 rows of 2100, window 2 x 2060, stride 3, padding 2 */
  const fv_pool2d_params p = {FV_POOL_MAX, 2, 2, 2100, 2, pool_out(2100, 2060, 3, 2, 2, 0), 2, 2060, 1, 3, 1, 2, 0};
  const size_t nx = (size_t)2 * 2 * 2100, ny = (size_t)2 * 2 * p.out_w;
  int8_t *x = xmalloc(nx), *want = xmalloc(ny), *got = xmalloc(ny);
  fill_s8(x, nx, 0);
  fv_pool2d_s8_ref(&p, 0, NULL, 0, x, want);
  for (int v = 0; v < NV; v++) {
    memset(got, 0x5a, ny);
    maxpool_fns[v](&p, x, got, 0, 4);
    check_s8(got, want, ny, "maxpool wide", v);
  }
  free(x), free(want), free(got);
}

static void test_resize2x(void **state) {
  (void)state;
  /* both index conventions the zoo uses for 2x give source i / 2 */
  const fv_resize_coord coords[2] = {FV_COORD_ASYMMETRIC, FV_COORD_HALF_PIXEL};
  const fv_resize_nearest modes[2] = {FV_NEAREST_FLOOR, FV_NEAREST_ROUND_PREFER_FLOOR};
  for (int it = 0; it < 200; it++) {
    const int c = rnd_range(1, 4), in_h = rnd_range(1, 9), in_w = it < 40 ? it + 1 : rnd_range(1, 200);
    const fv_resize_params p = {FV_RESIZE_NEAREST, coords[it & 1], modes[it & 1], c, in_h, in_w, 2 * in_h, 2 * in_w, 2.0f, 2.0f};
    for (int i = 0; i < 2 * in_w; i++) assert_int_equal(fv_resize_nearest_source(&p, i, in_w, 2 * in_w, 2.0f), i / 2);
    const size_t nx = (size_t)c * in_h * in_w, ny = 4 * nx;
    int8_t *x = xmalloc(nx), *want = xmalloc(ny + 1), *got = xmalloc(ny + 1);
    fill_s8(x, nx, 0);
    fv_resize_nearest_ref(&p, 1, x, want);
    for (int v = 0; v < NV; v++) {
      memset(got, 0x5a, ny + 1);
      int cut[4];
      bands(c * 2 * in_h, cut);
      for (int k = 0; k < 3; k++) resize_fns[v](x, in_h, in_w, got, cut[k], cut[k + 1]);
      check_s8(got, want, ny, "resize2x", v);
      assert_int_equal(got[ny], 0x5a);
    }
    free(x), free(want), free(got);
  }
}

/* The row-view forms: a random band of output rows of random channels, from a
 * buffer holding just the input rows it reads (random rows around them), into
 * one holding just its rows (a 0x5a row either side, left alone), against the
 * whole-tensor reference. */
typedef void (*pool_rows_fn)(const int8_t *, fv_rows_view, int, int8_t *, fv_rows_view, int, int, int, int);
static const pool_rows_fn pool_rows_fns[NV] = {fv_maxpool2x2_s8_rows_scalar, fv_maxpool2x2_s8_rows_avx2,
                                               fv_maxpool2x2_s8_rows_avx512, fv_maxpool2x2_s8_rows_neon};
typedef void (*resize_rows_fn)(const int8_t *, fv_rows_view, int, int8_t *, fv_rows_view, int, int, int);
static const resize_rows_fn resize_rows_fns[NV] = {fv_resize2x_s8_rows_scalar, fv_resize2x_s8_rows_avx2,
                                                   fv_resize2x_s8_rows_avx512, fv_resize2x_s8_rows_neon};

/* rows [r0, r1) of c planes of h x w into buf, which holds rows v; the rest of buf random */
static void rows_in(const int8_t *x, int c, int h, int w, fv_rows_view v, int r0, int r1, int8_t *buf) {
  fill_s8(buf, (size_t)c * v.rows * w, 0);
  for (int ch = 0; ch < c; ch++)
    memcpy(buf + ((size_t)ch * v.rows + (size_t)(r0 - v.row0)) * w, x + ((size_t)ch * h + r0) * w, (size_t)(r1 - r0) * w);
}

static void check_rows(const int8_t *yb, fv_rows_view yv, const int8_t *want, int c, int h, int w, int y0, int y1,
                       const char *what, int v) {
  for (int ch = 0; ch < c; ch++) {
    const int8_t *b = yb + (size_t)ch * yv.rows * w;
    check_s8(b + (size_t)(y0 - yv.row0) * w, want + ((size_t)ch * h + y0) * w, (size_t)(y1 - y0) * w, what, v);
    for (int i = 0; i < w; i++) {
      assert_int_equal(b[i], 0x5a);
      assert_int_equal(b[(size_t)(y1 - yv.row0) * w + i], 0x5a);
    }
  }
}

static void test_pool_resize_rows(void **state) {
  (void)state;
  for (int it = 0; it < 300; it++) {
    const int c = rnd_range(1, 4), in_h = rnd_range(2, 13), in_w = it < 40 ? it + 2 : rnd_range(2, 300);
    const int out_h = in_h / 2, out_w = in_w / 2, y0 = rnd_range(0, out_h - 1), y1 = rnd_range(y0 + 1, out_h);
    const fv_pool2d_params p = {FV_POOL_MAX, c, in_h, in_w, out_h, out_w, 2, 2, 2, 2, 0, 0, 0};
    const size_t nx = (size_t)c * in_h * in_w, ny = (size_t)c * out_h * out_w;
    int8_t *x = xmalloc(nx), *want = xmalloc(ny), *xb = xmalloc(nx + (size_t)4 * c * in_w), *yb = xmalloc(ny + (size_t)2 * c * out_w);
    fill_s8(x, nx, it % 6 == 0);
    fv_pool2d_s8_ref(&p, 0, NULL, 0, x, want);
    const fv_rows_view xv = {2 * y0 - rnd_range(0, 2), 2 * (y1 - y0) + 2}, yv = {y0 - 1, y1 - y0 + 2};
    rows_in(x, c, in_h, in_w, xv, 2 * y0, 2 * y1, xb);
    for (int v = 0; v < NV; v++) {
      memset(yb, 0x5a, (size_t)c * yv.rows * out_w);
      pool_rows_fns[v](xb, xv, in_w, yb, yv, out_w, c, y0, y1);
      check_rows(yb, yv, want, c, out_h, out_w, y0, y1, "maxpool2x2 rows", v);
    }
    free(x), free(want), free(xb), free(yb);
  }
  for (int it = 0; it < 300; it++) {
    const int c = rnd_range(1, 4), in_h = rnd_range(1, 9), in_w = it < 40 ? it + 1 : rnd_range(1, 200);
    const int out_h = 2 * in_h, out_w = 2 * in_w, y0 = rnd_range(0, out_h - 1), y1 = rnd_range(y0 + 1, out_h);
    const fv_resize_params p = {FV_RESIZE_NEAREST, FV_COORD_ASYMMETRIC, FV_NEAREST_FLOOR, c, in_h, in_w, out_h, out_w, 2.0f, 2.0f};
    const size_t nx = (size_t)c * in_h * in_w, ny = 4 * nx;
    int8_t *x = xmalloc(nx), *want = xmalloc(ny), *xb = xmalloc(nx + (size_t)4 * c * in_w), *yb = xmalloc(ny + (size_t)2 * c * out_w);
    fill_s8(x, nx, 0);
    fv_resize_nearest_ref(&p, 1, x, want);
    const int i0 = y0 / 2, i1 = (y1 - 1) / 2 + 1;  /* the input rows the band reads */
    const fv_rows_view xv = {i0 - rnd_range(0, 2), i1 - i0 + 2}, yv = {y0 - 1, y1 - y0 + 2};
    rows_in(x, c, in_h, in_w, xv, i0, i1, xb);
    for (int v = 0; v < NV; v++) {
      memset(yb, 0x5a, (size_t)c * yv.rows * out_w);
      resize_rows_fns[v](xb, xv, in_w, yb, yv, c, y0, y1);
      check_rows(yb, yv, want, c, out_h, out_w, y0, y1, "resize2x rows", v);
    }
    free(x), free(want), free(xb), free(yb);
  }
}

/* --- KernelApply int8 (kernel_apply.h) ------------------------------------------ */

typedef void (*kapply_fn)(const fv_kernel_apply_params *, const fv_mul_s8_params *, const int8_t *, fv_rows_view,
                          const int8_t *, fv_rows_view, int8_t *, fv_rows_view, int, int);
#define NKA 3
static const kapply_fn kapply_fns[NKA] = {fv_kernel_apply_s8_rows_ref, fv_kernel_apply_s8_rows_avx2,
                                         fv_kernel_apply_s8_rows_neon};
static const char *const kapply_name[NKA] = {"ref", "avx2", "neon"};

/* The AVX2 and NEON twins against the reference, bit for bit, over row views of a band
 * (the x rows with their halo, clamped to the image; nothing written outside
 * the output rows): windows 1 to 21, widths below, around and past the vector
 * of 8 plus the 2r edge pixels, extreme zero points and multipliers up to the
 * lowering's bound (M < 64: n >= 25). */
static void test_kernel_apply(void **state) {
  (void)state;
  static const int ks[] = {1, 3, 5, 7, 9, 21};
  for (int it = 0; it < 400; it++) {
    const int k = it < 6 ? ks[it] : it % 23 == 0 ? 21 : 2 * rnd_range(0, 4) + 1, r = (k - 1) / 2;
    const int c = rnd_range(1, 4), h = rnd_range(1, 12), w = it < 60 ? it % 30 + 1 : rnd_range(1, 90);
    const int y0 = rnd_range(0, h - 1), y1 = rnd_range(y0 + 1, h);
    const int lo = y0 - r < 0 ? 0 : y0 - r, hi = y1 + r > h ? h : y1 + r;
    const fv_kernel_apply_params p = {c, k, h, w};
    fv_mul_s8_params q = {it % 7 == 0 ? -128 : rnd_s8(), it % 5 == 0 ? -128 : rnd_s8(), it % 11 == 0 ? 127 : rnd_s8(),
                     {0, 0}, -128, 127};
    q.rq = rnd_rq(1);
    if (q.rq.n < 25) q.rq.n = rnd_range(25, 62);
    if (it % 9 == 0) q.out_min = rnd_range(-128, 0), q.out_max = rnd_range(q.out_min, 127);
    const size_t nx = (size_t)c * h * w, nw = (size_t)k * k * h * w;
    int8_t *x = xmalloc(nx), *wt = xmalloc(nw), *want = xmalloc(nx);
    fill_s8(x, nx, it % 6 == 0), fill_s8(wt, nw, it % 4 == 0);
    fv_kernel_apply_s8_rows_ref(&p, &q, x, (fv_rows_view){0, h}, wt, (fv_rows_view){0, h}, want, (fv_rows_view){0, h}, 0, h);
    const fv_rows_view xv = {lo - rnd_range(0, 2), hi - lo + 3}, wv = {y0 - rnd_range(0, 1), y1 - y0 + 2},
                       yv = {y0 - 1, y1 - y0 + 2};
    int8_t *xb = xmalloc((size_t)c * xv.rows * w), *wb = xmalloc((size_t)k * k * wv.rows * w),
           *yb = xmalloc((size_t)c * yv.rows * w);
    rows_in(x, c, h, w, xv, lo, hi, xb);
    rows_in(wt, k * k, h, w, wv, y0, y1, wb);
    for (int v = 0; v < NKA; v++) {
      memset(yb, 0x5a, (size_t)c * yv.rows * w);
      kapply_fns[v](&p, &q, xb, xv, wb, wv, yb, yv, y0, y1);
      for (int ch = 0; ch < c; ch++) {
        const int8_t *b = yb + (size_t)ch * yv.rows * w;
        for (int i = 0; i < w; i++) {
          assert_int_equal(b[i], 0x5a);
          assert_int_equal(b[(size_t)(y1 - yv.row0) * w + i], 0x5a);
        }
        for (size_t i = 0; i < (size_t)(y1 - y0) * w; i++)
          if (b[(size_t)(y0 - yv.row0) * w + i] != want[((size_t)ch * h + y0) * w + i]) {
            print_error("kernel_apply %s: k %d, %dx%dx%d, rows %d..%d: channel %d element %zu: got %d, want %d\n",
                        kapply_name[v], k, c, h, w, y0, y1, ch, i, b[(size_t)(y0 - yv.row0) * w + i],
                        want[((size_t)ch * h + y0) * w + i]);
            fail();
          }
      }
    }
    free(x), free(wt), free(want), free(xb), free(wb), free(yb);
  }
}

/* --- float elementwise -------------------------------------------------------- */

typedef void (*binary_fn)(fv_binary_op, const float *, int, const float *, int, float *, size_t);
static const binary_fn binary_fns[NV] = {fv_binary_f32_scalar, fv_binary_f32_avx2, fv_binary_f32_avx512, fv_binary_f32_neon};
typedef void (*unary_fn)(fv_activation, const float *, float *, size_t);
static const unary_fn unary_fns[NV] = {fv_unary_f32_ref, fv_unary_f32_avx2, fv_unary_f32_avx512, fv_unary_f32_neon};

static float rnd_special(void) {
  switch (rnd32() % 10) {
  case 0: return NAN;
  case 1: return -NAN;
  case 2: return rnd32() & 1 ? INFINITY : -INFINITY;
  case 3: return rnd32() & 1 ? 0.0f : -0.0f;
  case 4: return (float)(rnd32() % 1000) * (rnd32() & 1 ? 1e-42f : -1e-42f);
  case 5: return (float)rnd_range(-3, 3);  /* equal operands */
  default: return ((float)rnd32() / 4294967296.0f - 0.5f) * 100.0f;
  }
}

static void test_binary_f32(void **state) {
  (void)state;
  static const fv_binary_op ops[] = {FV_BINARY_ADD, FV_BINARY_SUB, FV_BINARY_MUL, FV_BINARY_DIV,
                                     FV_BINARY_MAX, FV_BINARY_MIN, FV_BINARY_POW};
  for (int it = 0; it < 350; it++) {
    const size_t n = rnd_len(it % 50) + 1;
    const fv_binary_op op = ops[it % 7];
    const int a_step = (it / 7) % 3 != 1, b_step = (it / 7) % 3 != 2;
    float *a = xmalloc(4 * n), *b = xmalloc(4 * n), *want = xmalloc(4 * n + 4), *got = xmalloc(4 * n + 4);
    for (size_t i = 0; i < n; i++) a[i] = rnd_special(), b[i] = rnd_special();
    const int64_t yd[4] = {1, 1, 1, (int64_t)n}, one[4] = {1, 1, 1, 1};
    fv_binary_f32_ref(op, a, a_step ? yd : one, b, b_step ? yd : one, want, yd);
    for (int v = 0; v < NV; v++) {
      memset(got, 0x5a, 4 * n + 4);
      binary_fns[v](op, a, a_step, b, b_step, got, n);
      /* two NaN operands: C leaves the payload open and GCC commutes + and * in the
       * reference itself, so there any NaN is the reference's answer */
      for (size_t i = 0; i < n; i++)
        if (isnan(a[a_step ? i : 0]) && isnan(b[b_step ? i : 0]) && isnan(got[i]) && isnan(want[i])) got[i] = want[i];
      check_f32(got, want, n, op == FV_BINARY_ADD ? "binary add" : op == FV_BINARY_SUB ? "binary sub" : op == FV_BINARY_MUL ? "binary mul" : op == FV_BINARY_DIV ? "binary div" : op == FV_BINARY_MAX ? "binary max" : op == FV_BINARY_MIN ? "binary min" : "binary pow", v);
      assert_int_equal(((unsigned char *)got)[4 * n], 0x5a);
    }
    free(a), free(b), free(want), free(got);
  }
}

static void test_unary_f32(void **state) {
  (void)state;
  const fv_activation acts[] = {{FV_UNARY_IDENTITY, 0, 0}, {FV_UNARY_RELU, 0, 0},        {FV_UNARY_LEAKY_RELU, 0.1f, 0},
                                {FV_UNARY_CLIP, 0.05f, INFINITY}, {FV_UNARY_CLIP, -1.0f, 0.0f}, {FV_UNARY_CLIP, 0.0f, 6.0f},
                                {FV_UNARY_ABS, 0, 0},      {FV_UNARY_NEG, 0, 0},         {FV_UNARY_LOG, 0, 0},
                                {FV_UNARY_EXP, 0, 0},      {FV_UNARY_TANH, 0, 0},        {FV_UNARY_SIGMOID, 0, 0}};
  const int nacts = (int)(sizeof acts / sizeof acts[0]);
  for (int it = 0; it < 12 * 25; it++) {
    const size_t n = rnd_len(it % 40);
    const fv_activation act = acts[it % nacts];
    float *x = xmalloc(4 * n + 4), *want = xmalloc(4 * n + 4), *got = xmalloc(4 * n + 4);
    for (size_t i = 0; i < n; i++) x[i] = rnd_special();
    for (size_t i = 0; i < n; i++) want[i] = fv_unary_f32(act, x[i]);  /* the definition, one element at a time */
    for (int v = 0; v < NV; v++) {
      memset(got, 0x5a, 4 * n + 4);
      unary_fns[v](act, x, got, n);
      check_f32(got, want, n, "unary", v);
      assert_int_equal(((unsigned char *)got)[4 * n], 0x5a);
    }
    free(x), free(want), free(got);
  }
}

/* --- graph-input clamp ----------------------------------------------------------- */

typedef size_t (*sanitize_fn)(const float *, size_t, float *);
static const sanitize_fn sanitize_fns[NV] = {fv_sanitize_f32_ref, fv_sanitize_f32_avx2, fv_sanitize_f32_avx512,
                                             fv_sanitize_f32_neon};

/* values at and around the limit, beyond it, and the specials (NaN payloads, signalling too) */
static float rnd_sanitize(void) {
  static const uint32_t bits[] = {0x7fc00000u, 0xffc00000u, 0x7f800001u, 0xff812345u, 0x7fbfffffu, 0x00000001u,
                                  0x80000001u, 0x007fffffu, 0x80000000u, 0x00000000u, 0x7f800000u, 0xff800000u};
  float f;
  switch (rnd32() % 8) {
  case 0: memcpy(&f, &bits[rnd32() % 12], 4); return f;
  case 1: {
    const float l = rnd32() & 1 ? FV_INPUT_LIMIT : -FV_INPUT_LIMIT;
    return rnd32() % 3 == 0 ? l : rnd32() & 1 ? nextafterf(l, 0.0f) : nextafterf(l, 2 * l);
  }
  case 2: return ((float)rnd32() / 4294967296.0f - 0.5f) * 1e6f;
  case 3: { uint32_t u = rnd32(); memcpy(&f, &u, 4); return f; }  /* any bits */
  default: return rnd_special();
  }
}

static void test_sanitize(void **state) {
  (void)state;
  for (int it = 0; it < 300; it++) {
    const size_t n = rnd_len(it % 60);
    float *x = xmalloc(4 * n + 4), *want = xmalloc(4 * n + 4), *got = xmalloc(4 * n + 4);
    for (size_t i = 0; i < n; i++) x[i] = rnd_sanitize();
    const size_t changed = fv_sanitize_f32_ref(x, n, want);
    for (int v = 0; v < NV; v++) {
      memset(got, 0x5a, 4 * n + 4);
      assert_int_equal(sanitize_fns[v](x, n, got), changed);
      check_f32(got, want, n, "sanitize", v);
      assert_int_equal(((unsigned char *)got)[4 * n], 0x5a);
      memcpy(got, x, 4 * n);  /* in place, as the interpreter calls it */
      assert_int_equal(sanitize_fns[v](got, n, got), changed);
      check_f32(got, want, n, "sanitize in place", v);
    }
    free(x), free(want), free(got);
  }
}

/* --- pixel (un)shuffle ------------------------------------------------------------ */

static void test_shuffle(void **state) {
  (void)state;
  static const size_t elems[] = {4, 1, 4, 2, 4, 8, 3};
  for (int it = 0; it < 100; it++) {
    const int block = it % 3 ? 2 : rnd_range(1, 3), c = rnd_range(1, 5), h = block * rnd_range(1, 7),
              w = block * rnd_range(1, 40) + (it % 4 == 1);  /* an odd width: the last column is dropped */
    const size_t elem = elems[it % 7], n = (size_t)c * h * w * elem;
    const fv_shuffle_order order = it & 1 ? FV_SHUFFLE_CRD : FV_SHUFFLE_DCR;
    unsigned char *x = xmalloc(n), *want = xmalloc(n), *got = xmalloc(n);
    for (size_t i = 0; i < n; i++) x[i] = (unsigned char)rnd32();
    /* the reference's typed copies against its per-element memcpy of the row form */
    fv_space_to_depth_rows_ref(order, block, c, h, w, elem, x, (fv_rows_view){0, h}, want, (fv_rows_view){0, h / block}, 0,
                               h / block);
    typedef void (*s2d_fn)(fv_shuffle_order, int, int, int, int, size_t, const void *, void *);
    static const s2d_fn s2d[NV] = {fv_space_to_depth_ref, fv_space_to_depth_avx2, fv_space_to_depth_avx512,
                                   fv_space_to_depth_neon};
    const size_t out = (size_t)c * block * block * (h / block) * (w / block) * elem;
    for (int v = 0; v < NV; v++) {
      memset(got, 0x5a, n);
      s2d[v](order, block, c, h, w, elem, x, got);
      if (memcmp(got, want, out)) print_error("space_to_depth %s: block %d, %d x %d x %d, elem %zu\n", vname[v], block, c, h, w, elem);
      assert_memory_equal(got, want, out);
    }
    /* depth to space of c * block^2 channels of h x w */
    const int dc = c * block * block;
    const size_t dn = (size_t)dc * h * w * elem;
    unsigned char *dx = xmalloc(dn), *dwant = xmalloc(dn), *dgot = xmalloc(dn);
    for (size_t i = 0; i < dn; i++) dx[i] = (unsigned char)rnd32();
    memset(dwant, 0x5a, dn);
    fv_depth_to_space_rows_ref(order, block, dc, h, w, elem, dx, (fv_rows_view){0, h}, dwant, (fv_rows_view){0, h * block}, 0,
                               h * block);
    memset(dgot, 0x5a, dn);
    fv_depth_to_space_ref(order, block, dc, h, w, elem, dx, dgot);
    assert_memory_equal(dgot, dwant, dn);
    free(x), free(want), free(got), free(dx), free(dwant), free(dgot);
  }
}

/* --- empty calls ------------------------------------------------------------------ */

/* The address just past a readable page, with an unmapped page after it: any read or
 * write through it faults.  A band holding no rows of a tensor calls its kernels with
 * n = 0 (or r0 == r1) and pointers one past its buffer, so every kernel must touch
 * nothing then. */
static void *guard_end(void) {
  const size_t page = (size_t)sysconf(_SC_PAGESIZE);
  unsigned char *p = mmap(NULL, 2 * page, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  assert_true(p != MAP_FAILED);
  assert_int_equal(mprotect(p + page, page, PROT_NONE), 0);
  return p + page;
}

static void test_zero_length(void **state) {
  (void)state;
  int8_t *s8 = guard_end(), table[256] = {0};
  float *f32 = guard_end();
  const fv_requant rq = {1 << 30, 20};
  const fv_add_s8_params ap = {0, 0, 0, 1 << 20, 1 << 20, 21, -128, 127};
  const fv_rows_view v = {0, 0};
  const fv_activation relu = {FV_UNARY_RELU, 0, 0};
  for (int k = 0; k < NV; k++) {
    requant_fns[k](s8, 0, 0, rq, 0, s8);
    lut_fns[k](table, s8, s8, 0);
    for (int steps = 0; steps < 4; steps++) {
      add_fns[k](&ap, s8, steps & 1, s8, steps >> 1, s8, 0);
      for (int op = FV_BINARY_ADD; op <= FV_BINARY_MIN; op++)
        binary_fns[k]((fv_binary_op)op, f32, steps & 1, f32, steps >> 1, f32, 0);
    }
    quant_fns[k](f32, 0, 1.0f, 0, s8);
    dequant_fns[k](s8, 0, 1.0f, 0, f32);
    unary_fns[k](relu, f32, f32, 0);
    assert_int_equal(sanitize_fns[k](f32, 0, f32), 0);
    pool_fns[k](s8, 2, 2, s8, 1, 1, 0, 0);
    resize_fns[k](s8, 1, 1, s8, 0, 0);
    pool_rows_fns[k](s8, v, 2, s8, v, 1, 1, 0, 0);
    resize_rows_fns[k](s8, v, 1, s8, v, 1, 0, 0);
  }
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_requantize), cmocka_unit_test(test_lut),          cmocka_unit_test(test_add),
      cmocka_unit_test(test_quantize),   cmocka_unit_test(test_maxpool),      cmocka_unit_test(test_maxpool_any),
      cmocka_unit_test(test_resize2x),
      cmocka_unit_test(test_pool_resize_rows), cmocka_unit_test(test_kernel_apply),
      cmocka_unit_test(test_binary_f32), cmocka_unit_test(test_unary_f32),    cmocka_unit_test(test_shuffle),
      cmocka_unit_test(test_sanitize),
      cmocka_unit_test(test_zero_length),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
