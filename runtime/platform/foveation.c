/* The arithmetic of foveated frames (foveation.h). */
#include "foveation.h"

#include <math.h>
#include <stddef.h>
#include <string.h>

static int imin(int a, int b) { return a < b ? a : b; }
static int imax(int a, int b) { return a > b ? a : b; }
static int log2_of(int v) {  /* v a power of two */
  int k = 0;
  while ((1 << k) < v) k++;
  return k;
}

int fv_fovea_ring_of(const fv_fovea_rings *r, int64_t d2, float *w) {
  const int b = r->blend;
  for (int j = -1; j + 1 < r->num_rings; j++) {
    const int64_t rad = j < 0 ? r->radius : r->outer[j], rb = rad + b;
    if (d2 <= rad * rad) {
      *w = 1;
      return j;
    }
    if (d2 < rb * rb) {
      *w = ((float)rb - sqrtf((float)d2)) / (float)b;
      return j;
    }
  }
  *w = 1;
  return r->num_rings - 1;
}

/* A source row added into a row of `full` boxes s wide, in order; inlined
 * with s a constant where it is one, so the loop vectorises across boxes. */
static inline void box_row_add(float *restrict d, const float *restrict row, int full, int s) {
  for (int x = 0; x < full; x++)
    for (int u = 0; u < s; u++) d[x] += row[x * s + u];
}

static void box_row(float *restrict d, const float *restrict row, int full, int s) {
  if (s == 2) box_row_add(d, row, full, 2);
  else if (s == 4) box_row_add(d, row, full, 4);
  else if (s == 8) box_row_add(d, row, full, 8);
  else box_row_add(d, row, full, s);
}

/* The rows of window (channel plane wp) whose source row is frame row v
 * (fv_window_gather: rows and columns clamped to the frame), from that row. */
static void window_rows_of(const fv_window *win, const float *row, int v, float *wp) {
  const int y_lo = imax(v == 0 ? 0 : v - win->y0, 0);
  const int y_hi = imin(v == win->frame_h - 1 ? win->h - 1 : v - win->y0, win->h - 1);
  const int in0 = imin(imax(-win->x0, 0), win->w), in1 = imin(imax(win->frame_w - win->x0, in0), win->w);
  for (int y = y_lo; y <= y_hi; y++) {
    float *dst = wp + (size_t)y * win->w;
    for (int x = 0; x < in0; x++) dst[x] = row[0];
    memcpy(dst + in0, row + win->x0 + in0, (size_t)(in1 - in0) * sizeof *dst);
    for (int x = in1; x < win->w; x++) dst[x] = row[win->frame_w - 1];
  }
}

void fv_fovea_box_down(int channels, const float *src, int frame_w, int frame_h, int s, float *dst) {
  fv_fovea_box_down_gather(channels, src, frame_w, frame_h, s, dst, NULL, NULL);
}

/* Each box sums its rows top to bottom, each row left to right, so a row of
 * boxes is summed in dst itself, one source row at a time, in that order. */
void fv_fovea_box_down_gather(int channels, const float *src, int frame_w, int frame_h, int s, float *dst,
                              const fv_window *win, float *window) {
  const int low_w = (frame_w + s - 1) / s, low_h = (frame_h + s - 1) / s, full = frame_w / s;  /* full: boxes s wide */
  for (int c = 0; c < channels; c++)
    for (int y = 0; y < low_h; y++) {
      float *d = dst + ((size_t)c * low_h + y) * low_w;
      const int y1 = imin(y * s + s, frame_h);
      for (int x = 0; x < low_w; x++) d[x] = 0;
      for (int v = y * s; v < y1; v++) {
        const float *row = src + ((size_t)c * frame_h + v) * frame_w;
        box_row(d, row, full, s);
        for (int x = full; x < low_w; x++)
          for (int u = x * s; u < frame_w; u++) d[x] += row[u];
        if (win) window_rows_of(win, row, v, window + (size_t)c * win->w * win->h);  /* while the row is in cache */
      }
      for (int x = 0; x < low_w; x++) d[x] /= (float)((y1 - y * s) * (imin(x * s + s, frame_w) - x * s));
    }
}

/* Bilinear sample position of frame pixel x at 1/s (s = 1 << log2_s): index
 * i0 and weight of i1 = i0 + 1, both clamped to [0, n). */
static void bilinear_tap(int x, int s, int log2_s, int n, int *i0, int *i1, float *frac) {
  const int num = 2 * x + 1 - s, den = 2 * s;
  const int i = num >= 0 ? num >> (log2_s + 1) : -((-num + den - 1) >> (log2_s + 1));  /* floor(num / den) */
  *frac = (float)(num - i * den) / (float)den;  /* exact: den is a power of two */
  *i0 = imin(imax(i, 0), n - 1), *i1 = imin(imax(i + 1, 0), n - 1);
}

/* Where layer l is read for frame pixel (x, y): the four taps' offsets in a
 * plane and the weights, or (direct) the pixel itself. */
typedef struct layer_taps {
  size_t at[4];  /* top left, top right, bottom left, bottom right */
  float fx, fy;
} layer_taps;

/* A layer's row of taps: what is the same along a row of the frame. */
typedef struct layer_row {
  size_t row0, row1;  /* the offsets of the two rows read */
  float fy;
  int log2_s;
} layer_row;

static layer_row row_of(const fv_fovea_layer *l, int frame_w, int y) {
  layer_row r = {(size_t)y * frame_w, 0, 0, 0};
  if (l->direct) return r;
  int y0, y1;
  r.log2_s = log2_of(l->scale);
  bilinear_tap(y, l->scale, r.log2_s, l->low_h, &y0, &y1, &r.fy);
  r.row0 = (size_t)y0 * l->pw, r.row1 = (size_t)y1 * l->pw;
  return r;
}

static layer_taps taps_of(const fv_fovea_layer *l, const layer_row *r, int x) {
  layer_taps t = {{r->row0 + x, 0, 0, 0}, 0, r->fy};
  if (l->direct) return t;
  int x0, x1;
  bilinear_tap(x, l->scale, r->log2_s, l->low_w, &x0, &x1, &t.fx);
  t.at[0] = r->row0 + x0, t.at[1] = r->row0 + x1, t.at[2] = r->row1 + x0, t.at[3] = r->row1 + x1;
  return t;
}

static float tap_value(const fv_fovea_layer *l, const layer_taps *t, size_t plane, int c) {
  if (l->direct) return l->data[c * plane + t->at[0]];
  const float *p = l->data + (size_t)c * l->pw * (size_t)l->ph, fx = t->fx, fy = t->fy;
  const float top = p[t->at[0]] * (1 - fx) + p[t->at[1]] * fx;
  const float bot = p[t->at[2]] * (1 - fx) + p[t->at[3]] * fx;
  return top * (1 - fy) + bot * fy;
}

/* Half the width of the row at dy that lies within radius rb (d2 <= rb * rb), or -1. */
static int half_span(int64_t rb, int64_t dy) {
  if (dy * dy > rb * rb) return -1;
  int64_t h = 0;
  while ((h + 1) * (h + 1) + dy * dy <= rb * rb) h++;
  return (int)h;
}

/* Pixels x0..x1 of row y beyond every seam: the last ring's upsample alone,
 * its taps found for a chunk of the row, then each plane's run written. */
static void outer_run(const fv_fovea_layer *l, const layer_row *row, int fw, size_t plane, int channels, int y, int x0,
                      int x1, float *out) {
  enum { CHUNK = 128 };
  layer_taps taps[CHUNK];
  for (int a = x0; a < x1; a += CHUNK) {
    const int n = x1 - a < CHUNK ? x1 - a : CHUNK;
    for (int i = 0; i < n; i++) taps[i] = taps_of(l, row, a + i);
    for (int c = 0; c < channels; c++) {
      float *o = out + c * plane + (size_t)y * fw + a;
      for (int i = 0; i < n; i++) o[i] = tap_value(l, &taps[i], plane, c);
    }
  }
}

size_t fv_fovea_composite_scratch(int channels, int frame_w) { return (size_t)(2 * channels + 3) * (size_t)frame_w; }

/* The last ring's upsample, separably, with a scratch of
 * fv_fovea_composite_scratch floats: the column taps once, each row of the
 * ring's output interpolated along x once (two kept: the rows of the taps
 * above and below), then each frame row their blend along y.  The same
 * operations in the same order as tap_value, so the same bits. */
typedef struct outer_rows {
  const fv_fovea_layer *l;
  int fw, channels, log2_s, have[2];
  int *x0, *x1;
  float *fx, *h[2];  /* h[k]: channels rows of fw, the ring row have[k] along x */
} outer_rows;

static outer_rows outer_rows_init(const fv_fovea_layer *l, int channels, int fw, float *scratch) {
  outer_rows o = {l, fw, channels, log2_of(l->scale), {-1, -1}, (int *)scratch, (int *)scratch + fw, scratch + 2 * fw,
                  {scratch + 3 * fw, scratch + 3 * fw + (size_t)channels * fw}};
  for (int x = 0; x < fw; x++) bilinear_tap(x, l->scale, o.log2_s, l->low_w, &o.x0[x], &o.x1[x], &o.fx[x]);
  return o;
}

/* Ring row iy along x: the slot that holds it, else computed into a slot other than `keep`. */
static const float *outer_row(outer_rows *o, int iy, int keep) {
  for (int k = 0; k < 2; k++)
    if (o->have[k] == iy) return o->h[k];
  const int k = keep == 0 ? 1 : 0;  /* keep: the slot the other tap reads, or -1 */
  const size_t plane = (size_t)o->l->pw * o->l->ph;
  for (int c = 0; c < o->channels; c++) {
    const float *restrict p = o->l->data + c * plane + (size_t)iy * o->l->pw;
    float *restrict h = o->h[k] + (size_t)c * o->fw;
    for (int x = 0; x < o->fw; x++) h[x] = p[o->x0[x]] * (1 - o->fx[x]) + p[o->x1[x]] * o->fx[x];
  }
  o->have[k] = iy;
  return o->h[k];
}

/* 8 floats as one GCC vector (AVX, or two NEON registers): -O2 does not
 * vectorise the loops of the separable composite on its own. */
typedef float f8 __attribute__((vector_size(32)));

/* Pixels [x0, x1) of frame row y: the last ring's upsample alone. */
static void outer_span(const float *top, const float *bot, float fy, int fw, size_t plane, int channels, int y, int x0,
                       int x1, float *out) {
  for (int c = 0; c < channels; c++) {
    const float *restrict t = top + (size_t)c * fw, *restrict b = bot + (size_t)c * fw;
    float *restrict o = out + c * plane + (size_t)y * fw;
    int x = x0;
    for (; x + 8 <= x1; x += 8) {  /* 8 lanes at once: the same operations on each lane as below */
      f8 tv, bv;
      memcpy(&tv, t + x, sizeof tv), memcpy(&bv, b + x, sizeof bv);
      const f8 ov = tv * (1 - fy) + bv * fy;
      memcpy(o + x, &ov, sizeof ov);
    }
    for (; x < x1; x++) o[x] = t[x] * (1 - fy) + b[x] * fy;
  }
}

void fv_fovea_composite(const fv_fovea_rings *r, const fv_window *win, int gx, int gy, int channels, const float *fov,
                        const fv_fovea_layer *layers, float *out, float *scratch) {
  const int fw = win->frame_w, fh = win->frame_h, last = r->num_rings - 1;
  const size_t plane = (size_t)fw * fh, wplane = (size_t)win->w * win->h;
  /* beyond this radius every pixel is the last ring's alone (fv_fovea_ring_of: past its inner seam) */
  const int64_t reach = (last > 0 ? r->outer[last - 1] : r->radius) + r->blend;
  const int fast = scratch && !layers[last].direct;
  outer_rows fast_rows = {0};
  if (fast) fast_rows = outer_rows_init(&layers[last], channels, fw, scratch);
  for (int y = 0; y < fh; y++) {
    layer_row rows[FV_FOVEA_MAX_RINGS];
    for (int k = 0; k < r->num_rings; k++) rows[k] = row_of(&layers[k], fw, y);
    const int half = half_span(reach, y - gy);
    const int xa = half < 0 ? fw : gx - half < 0 ? 0 : gx - half, xb = half < 0 ? fw : gx + half + 1 > fw ? fw : gx + half + 1;
    if (fast) {
      int y0, y1;
      float fy;
      bilinear_tap(y, layers[last].scale, fast_rows.log2_s, layers[last].low_h, &y0, &y1, &fy);
      const float *top = outer_row(&fast_rows, y0, -1);
      const float *bot = outer_row(&fast_rows, y1, top == fast_rows.h[0] ? 0 : 1);
      outer_span(top, bot, fy, fw, plane, channels, y, 0, xa, out);
      outer_span(top, bot, fy, fw, plane, channels, y, xb, fw, out);
    } else {
      outer_run(&layers[last], &rows[last], fw, plane, channels, y, 0, xa, out);
      outer_run(&layers[last], &rows[last], fw, plane, channels, y, xb, fw, out);
    }
    for (int x = xa; x < xb; x++) {
      const int64_t dx = x - gx, dy = y - gy;
      float w;
      const int j = fv_fovea_ring_of(r, dx * dx + dy * dy, &w);
      const size_t at = j < 0 ? (size_t)(y - win->y0) * win->w + (size_t)(x - win->x0) : 0;  /* in the window */
      float *o = out + (size_t)y * fw + x;
      const layer_taps in = j < 0 ? (layer_taps){{0}, 0, 0} : taps_of(&layers[j], &rows[j], x);
      const layer_taps next = w == 1 ? (layer_taps){{0}, 0, 0} : taps_of(&layers[j + 1], &rows[j + 1], x);
      for (int c = 0; c < channels; c++) {
        const float inner = j < 0 ? fov[c * wplane + at] : tap_value(&layers[j], &in, plane, c);
        o[c * plane] = w == 1 ? inner : inner * w + tap_value(&layers[j + 1], &next, plane, c) * (1 - w);
      }
    }
  }
}

int fv_fovea_place_axis(const fv_fovea_axis *a, int gaze, int reach, int *origin) {
  const int lo = imax(gaze - reach, 0), hi = imin(gaze + reach + 1, a->frame);  /* the seed */
  const int need_lo = imax(lo - a->need_lo[lo % a->align], 0), need_hi = imin(hi + a->need_hi[hi % a->align], a->pad);
  const int x0 = imin(need_lo / a->align * a->align, a->pad - a->size);
  *origin = x0;
  return need_hi > x0 + a->size ? -1 : 0;
}

void fv_fovea_written_rect(const fv_window *win, int pad_w, int pad_h, int margin, int r[4]) {
  r[0] = win->x0 > 0 ? win->x0 + margin : 0, r[1] = win->y0 > 0 ? win->y0 + margin : 0;
  r[2] = win->x0 + win->w < pad_w ? win->x0 + win->w - margin : pad_w;
  r[3] = win->y0 + win->h < pad_h ? win->y0 + win->h - margin : pad_h;
}

void fv_fovea_age_blocks(int *age, int bw, int bh, int align, int x0, int y0, int x1, int y1) {
  const int a = align;
  for (int by = 0; by < bh; by++)
    for (int bx = 0; bx < bw; bx++) {
      int *g = &age[by * bw + bx];
      *g = bx * a >= x0 && (bx + 1) * a <= x1 && by * a >= y0 && (by + 1) * a <= y1 ? 0 : imin(*g + 1, 1 << 20);
    }
}

/* Row by row of the state: each run of a stale block's pixels takes the
 * ring's row, nearest upsampled. */
void fv_fovea_refresh_state(const int *age, int bw, int bh, int align, int refresh, int channels, int h, int w, int s,
                            const float *ring_state, int rh, int rw, int ring_scale, float *state) {
  const int side = align / s, k = log2_of(ring_scale);  /* a block's side in state pixels */
  for (int y = 0; y < bh * side && y < h; y++) {
    const int *ages = age + (size_t)(y / side) * bw, ry = imin(y >> k, rh - 1);
    for (int bx = 0; bx < bw; bx++) {
      if (ages[bx] <= refresh) continue;
      for (int c = 0; c < channels; c++) {
        const float *src = ring_state + ((size_t)c * rh + ry) * rw;
        float *dst = state + ((size_t)c * h + y) * w;
        for (int x = bx * side; x < (bx + 1) * side; x++) dst[x] = src[imin(x >> k, rw - 1)];
      }
    }
  }
}

/* Runs of stale blocks along a row; a row that reads the same ring row as
 * the one above it in the same block row copies that row's runs. */
void fv_fovea_refresh_state_s8(const int *age, int bw, int bh, int align, int refresh, int channels, int h, int w, int s,
                               const int8_t *ring_state, int rh, int rw, int ring_scale, const int8_t table[256],
                               int8_t *state) {
  const int side = align / s, k = log2_of(ring_scale);
  for (int y = 0; y < bh * side && y < h; y++) {
    const int *ages = age + (size_t)(y / side) * bw, ry = imin(y >> k, rh - 1);
    const int same_as_above = y % side && ry == imin((y - 1) >> k, rh - 1);
    for (int b0 = 0, b1; b0 < bw; b0 = b1) {
      for (b1 = b0 + 1; b1 < bw && (ages[b1] > refresh) == (ages[b0] > refresh); b1++) {}
      if (ages[b0] <= refresh) continue;
      const int x0 = b0 * side, x1 = imin(b1 * side, w);
      for (int c = 0; c < channels; c++) {
        int8_t *dst = state + ((size_t)c * h + y) * w;
        if (same_as_above) {
          memcpy(dst + x0, dst - w + x0, (size_t)(x1 - x0));
          continue;
        }
        const int8_t *src = ring_state + ((size_t)c * rh + ry) * rw;
        for (int x = x0; x < x1; x++) dst[x] = table[(uint8_t)src[imin(x >> k, rw - 1)]];
      }
    }
  }
}
