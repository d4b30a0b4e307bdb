/* The reference kernels against independent formulations: convolution as
 * im2col + matrix product, pooling and resizing by brute force or known values,
 * shuffles and pads by their inverses.  Runs on the host and under qemu. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "fovea/kernels.h"

static uint32_t rng_state = 12345;
static float frand(void) {  /* xorshift: the same sequence on every target */
  rng_state ^= rng_state << 13;
  rng_state ^= rng_state >> 17;
  rng_state ^= rng_state << 5;
  return (float)(rng_state & 0xffffff) / (float)0x1000000 * 2.0f - 1.0f;
}

static float *random_buf(size_t n) {
  float *p = malloc((n ? n : 1) * sizeof *p);
  assert_non_null(p);
  for (size_t i = 0; i < n; i++) p[i] = frand();
  return p;
}

/* im2col: one row of in_c*k_h*k_w taps per output pixel, zeros for padding. */
static void conv_by_im2col(const fv_conv2d_params *p, const float *x, const float *w, const float *b, double *y) {
  int taps = p->in_c * p->k_h * p->k_w;
  double *col = calloc((size_t)taps, sizeof *col);
  assert_non_null(col);
  for (int oy = 0; oy < p->out_h; oy++)
    for (int ox = 0; ox < p->out_w; ox++) {
      int t = 0;
      for (int c = 0; c < p->in_c; c++)
        for (int ky = 0; ky < p->k_h; ky++)
          for (int kx = 0; kx < p->k_w; kx++, t++) {
            int iy = oy * p->stride_h - p->pad_top + ky * p->dil_h, ix = ox * p->stride_w - p->pad_left + kx * p->dil_w;
            col[t] = iy >= 0 && iy < p->in_h && ix >= 0 && ix < p->in_w ? x[((size_t)c * p->in_h + iy) * p->in_w + ix] : 0.0;
          }
      for (int o = 0; o < p->out_c; o++) {
        double acc = b ? b[o] : 0.0;
        for (t = 0; t < taps; t++) acc += col[t] * w[(size_t)o * taps + t];
        y[((size_t)o * p->out_h + oy) * p->out_w + ox] = acc;
      }
    }
  free(col);
}

static void test_conv_matches_im2col(void **state) {
  (void)state;
  static const int shapes[][10] = {
      /* in_c h w out_c k s pad dil */
      {1, 1, 1, 1, 1, 1, 0, 1}, {3, 7, 5, 5, 3, 1, 1, 1}, {17, 9, 11, 3, 3, 2, 1, 1}, {4, 12, 12, 9, 5, 1, 2, 1},
      {6, 10, 13, 7, 3, 1, 2, 2}, {2, 15, 8, 33, 1, 2, 0, 1}, {5, 6, 6, 4, 7, 1, 3, 1}, {8, 16, 16, 16, 3, 2, 0, 1},
  };
  for (size_t s = 0; s < sizeof shapes / sizeof shapes[0]; s++) {
    const int *d = shapes[s];
    fv_conv2d_params p = {.in_c = d[0], .in_h = d[1], .in_w = d[2], .out_c = d[3], .k_h = d[4], .k_w = d[4],
                          .stride_h = d[5], .stride_w = d[5], .pad_top = d[6], .pad_left = d[6],
                          .dil_h = d[7], .dil_w = d[7], .act = {FV_UNARY_IDENTITY, 0, 0}};
    p.out_h = (p.in_h + 2 * d[6] - d[7] * (d[4] - 1) - 1) / d[5] + 1;
    p.out_w = (p.in_w + 2 * d[6] - d[7] * (d[4] - 1) - 1) / d[5] + 1;
    size_t nx = (size_t)p.in_c * p.in_h * p.in_w, nw = (size_t)p.out_c * p.in_c * p.k_h * p.k_w;
    size_t ny = (size_t)p.out_c * p.out_h * p.out_w;
    float *x = random_buf(nx), *w = random_buf(nw), *b = random_buf((size_t)p.out_c);
    float *y = malloc(ny * sizeof *y), *y64 = malloc(ny * sizeof *y64);
    double *ref = malloc(ny * sizeof *ref);
    conv_by_im2col(&p, x, w, b, ref);
    fv_conv2d_f32_ref(&p, x, w, b, y);
    fv_conv2d_f32_acc64_ref(&p, x, w, b, y64);
    for (size_t i = 0; i < ny; i++) {
      /* float accumulation of n terms of magnitude <= 1: error well under n * 2^-23 */
      double tol = 1e-6 * (p.in_c * p.k_h * p.k_w + 1);
      if (fabs(y[i] - ref[i]) > tol) fail_msg("shape %zu element %zu: %g vs %g", s, i, y[i], ref[i]);
      if (fabs(y64[i] - ref[i]) > 1e-6 * fabs(ref[i]) + 1e-7) fail_msg("acc64 shape %zu element %zu", s, i);
    }
    /* a fused activation is the activation applied to the plain result */
    p.act = (fv_activation){FV_UNARY_LEAKY_RELU, 0.1f, 0};
    float *ya = malloc(ny * sizeof *ya);
    fv_conv2d_f32_ref(&p, x, w, b, ya);
    for (size_t i = 0; i < ny; i++) assert_true(ya[i] == (y[i] >= 0 ? y[i] : y[i] * 0.1f));
    free(x), free(w), free(b), free(y), free(y64), free(ref), free(ya);
  }
}

static void test_pool_brute_force(void **state) {
  (void)state;
  int c = 3, h = 9, w = 7;
  float *x = random_buf((size_t)c * h * w);
  /* 3x3 stride 2 pad 1: out 5x4 */
  fv_pool2d_params p = {FV_POOL_MAX, c, h, w, 5, 4, 3, 3, 2, 2, 1, 1, 0};
  float y[3 * 5 * 4], ya[3 * 5 * 4], yi[3 * 5 * 4];
  fv_pool2d_f32_ref(&p, x, y);
  p.kind = FV_POOL_AVG;
  fv_pool2d_f32_ref(&p, x, ya);
  p.count_include_pad = 1;
  fv_pool2d_f32_ref(&p, x, yi);
  for (int ch = 0; ch < c; ch++)
    for (int oy = 0; oy < 5; oy++)
      for (int ox = 0; ox < 4; ox++) {
        float best = -INFINITY;
        double sum = 0;
        int n = 0;
        for (int iy = oy * 2 - 1; iy <= oy * 2 + 1; iy++)
          for (int ix = ox * 2 - 1; ix <= ox * 2 + 1; ix++)
            if (iy >= 0 && iy < h && ix >= 0 && ix < w) {
              float v = x[(ch * h + iy) * w + ix];
              best = v > best ? v : best;
              sum += v;
              n++;
            }
        int k = (ch * 5 + oy) * 4 + ox;
        assert_true(y[k] == best);
        assert_true(fabs(ya[k] - sum / n) < 1e-6);
        assert_true(fabs(yi[k] - sum / 9) < 1e-6);
      }
  free(x);
}

static void test_resize_known_values(void **state) {
  (void)state;
  float x[4] = {1, 2, 3, 4};  /* 1 channel, 2x2 */
  float y[16];
  fv_resize_params p = {FV_RESIZE_NEAREST, FV_COORD_ASYMMETRIC, FV_NEAREST_FLOOR, 1, 2, 2, 4, 4, 2, 2};
  fv_resize_f32_ref(&p, x, y);
  for (int i = 0; i < 16; i++) assert_true(y[i] == x[(i / 4 / 2) * 2 + (i % 4) / 2]);
  /* bilinear align_corners 2->3: the middle is the mean of the corners */
  float z[9];
  p = (fv_resize_params){FV_RESIZE_LINEAR, FV_COORD_ALIGN_CORNERS, FV_NEAREST_FLOOR, 1, 2, 2, 3, 3, 1.5f, 1.5f};
  fv_resize_f32_ref(&p, x, z);
  assert_true(z[0] == 1 && z[2] == 2 && z[6] == 3 && z[8] == 4);
  assert_true(fabsf(z[4] - 2.5f) < 1e-6f && fabsf(z[1] - 1.5f) < 1e-6f);
  /* half-pixel 2->4: edges clamp, interior at 1/4 and 3/4 */
  p = (fv_resize_params){FV_RESIZE_LINEAR, FV_COORD_HALF_PIXEL, FV_NEAREST_FLOOR, 1, 2, 2, 4, 4, 2, 2};
  fv_resize_f32_ref(&p, x, y);
  assert_true(y[0] == 1 && y[3] == 2 && y[12] == 3 && y[15] == 4);
  assert_true(fabsf(y[1] - 1.25f) < 1e-6f && fabsf(y[2] - 1.75f) < 1e-6f);
}

static void test_shuffles_invert_each_other(void **state) {
  (void)state;
  int c = 3, h = 6, w = 4, b = 2;
  size_t n = (size_t)c * h * w;
  float *x = random_buf(n), *s = malloc(n * sizeof *s), *r = malloc(n * sizeof *r);
  for (int order = 0; order < 2; order++) {
    fv_space_to_depth_ref((fv_shuffle_order)order, b, c, h, w, sizeof *x, x, s);
    fv_depth_to_space_ref((fv_shuffle_order)order, b, c * b * b, h / b, w / b, sizeof *x, s, r);
    assert_memory_equal(x, r, n * sizeof *x);
  }
  /* ONNX SpaceToDepth (DCR): out[(by*b + bx)*C + c][y][x] = in[c][y*b + by][x*b + bx] */
  fv_space_to_depth_ref(FV_SHUFFLE_DCR, b, c, h, w, sizeof *x, x, s);
  assert_true(s[((1 * b + 0) * c + 2) * (h / b) * (w / b) + 1 * (w / b) + 1] == x[(2 * h + 1 * b + 1) * w + 1 * b + 0]);
  /* PyTorch pixel_unshuffle (CRD): out[c*b*b + by*b + bx] */
  fv_space_to_depth_ref(FV_SHUFFLE_CRD, b, c, h, w, sizeof *x, x, s);
  assert_true(s[(2 * b * b + 1 * b + 0) * (h / b) * (w / b) + 1 * (w / b) + 1] == x[(2 * h + 1 * b + 1) * w + 1 * b + 0]);
  free(x), free(s), free(r);
}

/* Copies rows [r0, r1) of every plane of an NCHW tensor (h rows of w floats)
 * into a buffer holding rows [v.row0, v.row0 + v.rows). */
static void copy_rows_in(const float *x, int c, int h, int w, fv_rows_view v, int r0, int r1, float *buf) {
  for (int ch = 0; ch < c; ch++)
    for (int r = r0; r < r1; r++) memcpy(buf + ((size_t)ch * v.rows + (r - v.row0)) * w, x + ((size_t)ch * h + r) * w, sizeof *x * w);
}

/* The shuffles' row forms over views: every band of output rows, computed
 * from a buffer holding just its input rows into one holding just its output
 * rows (with garbage rows around both), equals the whole-tensor kernel's rows. */
static void test_shuffle_rows_match_whole(void **state) {
  (void)state;
  const int c = 3, h = 10, w = 6, b = 2, oh = h / b, ow = w / b, oc = c * b * b;
  float *x = random_buf((size_t)c * h * w), *s = malloc(sizeof *s * c * h * w), *d = malloc(sizeof *d * c * h * w);
  float *xb = malloc(sizeof *xb * c * (h + 4) * w), *yb = malloc(sizeof *yb * c * (h + 4) * w);
  for (int order = 0; order < 2; order++) {
    fv_space_to_depth_ref((fv_shuffle_order)order, b, c, h, w, sizeof *x, x, s);
    fv_depth_to_space_ref((fv_shuffle_order)order, b, oc, oh, ow, sizeof *x, s, d);
    for (int y0 = 0; y0 < oh; y0++)
      for (int y1 = y0 + 1; y1 <= oh; y1++) {  /* SpaceToDepth: output rows [y0, y1) read input rows [y0*b, y1*b) */
        const fv_rows_view xv = {y0 * b - 1, (y1 - y0) * b + 2}, yv = {y0 - 1, y1 - y0 + 2};
        for (size_t i = 0; i < (size_t)c * xv.rows * w; i++) xb[i] = -7.0f;
        copy_rows_in(x, c, h, w, xv, y0 * b, y1 * b, xb);
        fv_space_to_depth_rows_ref((fv_shuffle_order)order, b, c, h, w, sizeof *x, xb, xv, yb, yv, y0, y1);
        for (int ch = 0; ch < oc; ch++)
          assert_memory_equal(yb + ((size_t)ch * yv.rows + 1) * ow, s + ((size_t)ch * oh + y0) * ow, sizeof *s * ow * (y1 - y0));
      }
    for (int y0 = 0; y0 < h; y0++)
      for (int y1 = y0 + 1; y1 <= h; y1++) {  /* DepthToSpace: output rows [y0, y1) read [y0/b, (y1-1)/b + 1) */
        const int i0 = y0 / b, i1 = (y1 - 1) / b + 1;
        const fv_rows_view xv = {i0 - 1, i1 - i0 + 2}, yv = {y0 - 1, y1 - y0 + 2};
        copy_rows_in(s, oc, oh, ow, xv, i0, i1, xb);
        fv_depth_to_space_rows_ref((fv_shuffle_order)order, b, oc, oh, ow, sizeof *x, xb, xv, yb, yv, y0, y1);
        for (int ch = 0; ch < c; ch++)
          assert_memory_equal(yb + ((size_t)ch * yv.rows + 1) * w, d + ((size_t)ch * h + y0) * w, sizeof *d * w * (y1 - y0));
      }
  }
  free(x), free(s), free(d), free(xb), free(yb);
}

/* Rows [r0, r1) of c planes of h x w elements of `elem` bytes into a buffer that holds rows v. */
static void copy_rows_bytes(const void *x, int c, int h, int w, size_t elem, fv_rows_view v, int r0, int r1, void *buf) {
  for (int ch = 0; ch < c; ch++)
    for (int r = r0; r < r1; r++)
      memcpy((char *)buf + (((size_t)ch * v.rows + (size_t)(r - v.row0)) * w) * elem,
             (const char *)x + (((size_t)ch * h + r) * w) * elem, elem * w);
}

/* Checks rows [y0, y1) of a band buffer yb (view yv, 2 rows before y0, 1
 * after) against the whole tensor, and that the rows around them are
 * untouched (0x5a). */
static void check_band_rows(const void *yb, fv_rows_view yv, const void *whole, int c, int h, int w, size_t elem, int y0,
                            int y1) {
  const size_t row = (size_t)w * elem;
  for (int ch = 0; ch < c; ch++) {
    const char *b = (const char *)yb + (size_t)ch * yv.rows * row;
    assert_memory_equal(b + (size_t)(y0 - yv.row0) * row, (const char *)whole + ((size_t)ch * h + y0) * row, row * (y1 - y0));
    for (size_t i = 0; i < row * 2; i++) assert_int_equal((unsigned char)b[i], 0x5a);
    for (size_t i = 0; i < row; i++) assert_int_equal((unsigned char)b[(size_t)(y1 - yv.row0) * row + i], 0x5a);
  }
}

/* Pooling and nearest resizing over views: every band of output rows, from a
 * buffer holding just the input rows it reads (and huge values around them:
 * a max would pick them up), equals the whole-tensor kernel's rows. */
static void test_pool_resize_rows_match_whole(void **state) {
  (void)state;
  const fv_pool2d_params ps[] = {
      {FV_POOL_MAX, 3, 9, 13, 4, 6, 2, 2, 2, 2, 0, 0, 0},  {FV_POOL_MAX, 2, 8, 10, 4, 5, 2, 2, 2, 2, 0, 0, 0},
      {FV_POOL_MAX, 5, 7, 11, 7, 11, 3, 3, 1, 1, 1, 1, 0}, {FV_POOL_AVG, 3, 9, 13, 5, 7, 3, 3, 2, 2, 1, 1, 1},
      {FV_POOL_AVG, 2, 8, 9, 8, 9, 3, 3, 1, 1, 1, 1, 0},
  };
  for (size_t i = 0; i < sizeof ps / sizeof ps[0]; i++) {
    const fv_pool2d_params *p = &ps[i];
    const size_t nx = (size_t)p->c * p->in_h * p->in_w, ny = (size_t)p->c * p->out_h * p->out_w;
    float *x = random_buf(nx), *want = malloc(sizeof *want * ny);
    float *xb = malloc(sizeof *xb * p->c * (p->in_h + 2) * p->in_w), *yb = malloc(sizeof *yb * p->c * (p->out_h + 3) * p->out_w);
    fv_pool2d_f32_ref(p, x, want);
    for (int y0 = 0; y0 < p->out_h; y0++)
      for (int y1 = y0 + 1; y1 <= p->out_h; y1++) {
        int lo = y0 * p->stride_h - p->pad_top, hi = (y1 - 1) * p->stride_h - p->pad_top + p->k_h;
        lo = lo < 0 ? 0 : lo, hi = hi > p->in_h ? p->in_h : hi;
        const fv_rows_view xv = {lo - 1, hi - lo + 2}, yv = {y0 - 2, y1 - y0 + 3};
        for (size_t k = 0; k < (size_t)p->c * xv.rows * p->in_w; k++) xb[k] = 1e30f;
        memset(yb, 0x5a, sizeof *yb * p->c * yv.rows * p->out_w);
        copy_rows_bytes(x, p->c, p->in_h, p->in_w, sizeof *x, xv, lo, hi, xb);
        fv_pool2d_f32_rows_ref(p, xb, xv, yb, yv, y0, y1);
        check_band_rows(yb, yv, want, p->c, p->out_h, p->out_w, sizeof *yb, y0, y1);
      }
    free(x), free(want), free(xb), free(yb);
  }
  const fv_resize_params rs[] = {
      {FV_RESIZE_NEAREST, FV_COORD_ASYMMETRIC, FV_NEAREST_FLOOR, 3, 5, 7, 10, 14, 2.0f, 2.0f},
      {FV_RESIZE_NEAREST, FV_COORD_HALF_PIXEL, FV_NEAREST_ROUND_PREFER_FLOOR, 2, 4, 3, 8, 6, 2.0f, 2.0f},
      {FV_RESIZE_NEAREST, FV_COORD_HALF_PIXEL, FV_NEAREST_ROUND_PREFER_FLOOR, 2, 4, 5, 11, 7, 11.0f / 4, 7.0f / 5},
  };
  const size_t elems[3] = {1, 2, 4};
  for (size_t i = 0; i < sizeof rs / sizeof rs[0]; i++)
    for (int e = 0; e < 3; e++) {
      const fv_resize_params *p = &rs[i];
      const size_t elem = elems[e], nx = (size_t)p->c * p->in_h * p->in_w, ny = (size_t)p->c * p->out_h * p->out_w;
      unsigned char *x = malloc(nx * elem), *want = malloc(ny * elem);
      unsigned char *xb = malloc(elem * p->c * (p->in_h + 2) * p->in_w), *yb = malloc(elem * p->c * (p->out_h + 3) * p->out_w);
      for (size_t k = 0; k < nx * elem; k++) x[k] = (unsigned char)(frand() * 127.0f);
      fv_resize_nearest_ref(p, elem, x, want);
      for (int y0 = 0; y0 < p->out_h; y0++)
        for (int y1 = y0 + 1; y1 <= p->out_h; y1++) {
          const int lo = fv_resize_nearest_source(p, y0, p->in_h, p->out_h, p->scale_h);
          const int hi = fv_resize_nearest_source(p, y1 - 1, p->in_h, p->out_h, p->scale_h) + 1;
          const fv_rows_view xv = {lo - 1, hi - lo + 2}, yv = {y0 - 2, y1 - y0 + 3};
          memset(xb, 0xa5, elem * p->c * xv.rows * p->in_w);
          memset(yb, 0x5a, elem * p->c * yv.rows * p->out_w);
          copy_rows_bytes(x, p->c, p->in_h, p->in_w, elem, xv, lo, hi, xb);
          fv_resize_nearest_rows_ref(p, elem, xb, xv, yb, yv, y0, y1);
          check_band_rows(yb, yv, want, p->c, p->out_h, p->out_w, elem, y0, y1);
        }
      free(x), free(want), free(xb), free(yb);
    }
}

static void test_pad_slice_concat_roundtrip(void **state) {
  (void)state;
  int64_t xd[4] = {1, 3, 5, 4}, before[4] = {0, 1, 2, 1}, pd[4] = {1, 5, 8, 7};
  size_t n = 60, np = 280;
  float *x = random_buf(n), *p = malloc(np * sizeof *p), *back = malloc(n * sizeof *back);
  const float half = 0.5f;
  fv_pad_ref(x, xd, before, &half, p, pd, sizeof *x);
  int64_t one[4] = {1, 1, 1, 1};
  fv_slice_ref(p, pd, before, one, back, xd, sizeof *x);
  assert_memory_equal(x, back, n * sizeof *x);
  assert_true(p[0] == 0.5f && p[np - 1] == 0.5f);
  /* concat along channels then slice each part back out */
  int64_t cd[4] = {1, 6, 5, 4}, start[4] = {0, 3, 0, 0};
  float *cat = malloc(2 * n * sizeof *cat);
  fv_concat_part_ref(x, xd, 1, 0, cat, cd, sizeof *x);
  fv_concat_part_ref(back, xd, 1, 3, cat, cd, sizeof *x);
  fv_slice_ref(cat, cd, start, one, back, xd, sizeof *x);
  assert_memory_equal(x, back, n * sizeof *x);
  free(x), free(p), free(back), free(cat);
}

static void test_binary_broadcast_and_unary(void **state) {
  (void)state;
  int64_t ad[4] = {1, 3, 4, 5}, bd[4] = {1, 3, 1, 1}, sd[4] = {1, 1, 1, 1};
  float *a = random_buf(60), b[3] = {2, -1, 0.5f}, s[1] = {3}, y[60];
  fv_binary_f32_ref(FV_BINARY_MUL, a, ad, b, bd, y, ad);
  for (int i = 0; i < 60; i++) assert_true(y[i] == a[i] * b[i / 20]);
  fv_binary_f32_ref(FV_BINARY_SUB, s, sd, a, ad, y, ad);
  for (int i = 0; i < 60; i++) assert_true(y[i] == 3 - a[i]);
  fv_binary_f32_ref(FV_BINARY_MAX, a, ad, s, sd, y, ad);
  for (int i = 0; i < 60; i++) assert_true(y[i] == 3);
  assert_true(fv_unary_f32((fv_activation){FV_UNARY_CLIP, -1, 1}, 5) == 1);
  assert_true(fv_unary_f32((fv_activation){FV_UNARY_LEAKY_RELU, 0.1f, 0}, -2) == -0.2f);
  assert_true(fabsf(fv_unary_f32((fv_activation){FV_UNARY_ELU, 1, 0}, -1) - (expf(-1) - 1)) < 1e-7f);
  assert_true(fabsf(fv_unary_f32((fv_activation){FV_UNARY_SIGMOID, 0, 0}, 0) - 0.5f) < 1e-7f);
  assert_true(fv_unary_f32((fv_activation){FV_UNARY_POW, 2, 0}, 3) == 9);
  free(a);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_conv_matches_im2col),     cmocka_unit_test(test_pool_brute_force),
      cmocka_unit_test(test_resize_known_values),     cmocka_unit_test(test_shuffles_invert_each_other),
      cmocka_unit_test(test_shuffle_rows_match_whole), cmocka_unit_test(test_pool_resize_rows_match_whole),
      cmocka_unit_test(test_pad_slice_concat_roundtrip), cmocka_unit_test(test_binary_broadcast_and_unary),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
