/* The arithmetic of foveated frames (foveation.h). */
#include "foveation.h"

#include <math.h>
#include <stddef.h>

static int imin(int a, int b) { return a < b ? a : b; }
static int imax(int a, int b) { return a > b ? a : b; }
static int floor_div(int a, int b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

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

void fv_fovea_box_down(int channels, const float *src, int frame_w, int frame_h, int s, float *dst) {
  const int low_w = (frame_w + s - 1) / s, low_h = (frame_h + s - 1) / s;
  for (int c = 0; c < channels; c++)
    for (int y = 0; y < low_h; y++)
      for (int x = 0; x < low_w; x++) {
        const int y1 = imin(y * s + s, frame_h), x1 = imin(x * s + s, frame_w);
        float sum = 0;
        for (int v = y * s; v < y1; v++)
          for (int u = x * s; u < x1; u++) sum += src[((size_t)c * frame_h + v) * frame_w + u];
        dst[((size_t)c * low_h + y) * low_w + x] = sum / (float)((y1 - y * s) * (x1 - x * s));
      }
}

/* Bilinear sample position of frame pixel x at 1/s: index i0 and weight of
 * i1 = i0 + 1, both clamped to [0, n). */
static void bilinear_tap(int x, int s, int n, int *i0, int *i1, float *frac) {
  const int num = 2 * x + 1 - s, den = 2 * s, i = floor_div(num, den);
  *frac = (float)(num - i * den) / (float)den;  /* exact: den is a power of two */
  *i0 = imin(imax(i, 0), n - 1), *i1 = imin(imax(i + 1, 0), n - 1);
}

float fv_fovea_layer_value(const fv_fovea_layer *l, int frame_w, int frame_h, int c, int x, int y) {
  if (l->direct) return l->data[((size_t)c * frame_h + y) * frame_w + x];
  int x0, x1, y0, y1;
  float fx, fy;
  bilinear_tap(y, l->scale, l->low_h, &y0, &y1, &fy);
  bilinear_tap(x, l->scale, l->low_w, &x0, &x1, &fx);
  const size_t pw = (size_t)l->pw;
  const float *p = l->data + (size_t)c * pw * (size_t)l->ph;
  const float top = p[(size_t)y0 * pw + x0] * (1 - fx) + p[(size_t)y0 * pw + x1] * fx;
  const float bot = p[(size_t)y1 * pw + x0] * (1 - fx) + p[(size_t)y1 * pw + x1] * fx;
  return top * (1 - fy) + bot * fy;
}

void fv_fovea_composite(const fv_fovea_rings *r, const fv_window *win, int gx, int gy, int channels, const float *fov,
                        const fv_fovea_layer *layers, float *out) {
  const int fw = win->frame_w, fh = win->frame_h;
  const size_t plane = (size_t)fw * fh, wplane = (size_t)win->w * win->h;
  for (int y = 0; y < fh; y++)
    for (int x = 0; x < fw; x++) {
      const int64_t dx = x - gx, dy = y - gy;
      float w;
      const int j = fv_fovea_ring_of(r, dx * dx + dy * dy, &w);
      const size_t at = j < 0 ? (size_t)(y - win->y0) * win->w + (size_t)(x - win->x0) : 0;  /* in the window */
      float *o = out + (size_t)y * fw + x;
      for (int c = 0; c < channels; c++) {
        const float inner = j < 0 ? fov[c * wplane + at] : fv_fovea_layer_value(&layers[j], fw, fh, c, x, y);
        o[c * plane] = w == 1 ? inner : inner * w + fv_fovea_layer_value(&layers[j + 1], fw, fh, c, x, y) * (1 - w);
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

void fv_fovea_refresh_state(const int *age, int bw, int bh, int align, int refresh, int channels, int h, int w, int s,
                            const float *ring_state, int rh, int rw, int ring_scale, float *state) {
  const int a = align;
  for (int by = 0; by < bh; by++)
    for (int bx = 0; bx < bw; bx++) {
      if (age[by * bw + bx] <= refresh) continue;
      for (int c = 0; c < channels; c++)
        for (int y = by * a / s; y < (by + 1) * a / s; y++)
          for (int x = bx * a / s; x < (bx + 1) * a / s; x++) {
            const int ry = imin(y / ring_scale, rh - 1), rx = imin(x / ring_scale, rw - 1);
            state[((size_t)c * h + y) * w + x] = ring_state[((size_t)c * rh + ry) * rw + rx];
          }
    }
}
