/* The driver of the general int8 max pooling, fv_maxpool_s8_<isa> (ukernels.h):
 * any window, stride and padding fv_pool2d_s8_ref takes, bit for bit its
 * FV_POOL_MAX result.  Separable: for each output row, the max down the
 * window's rows that lie inside the input (a column max, into a stack buffer),
 * then the max along each window's columns.  Columns outside the input and
 * a window with no row inside read -128, the reference's starting value, so
 * they change nothing, as the reference's skipped cells.  Max is exact and
 * order-free, hence the same bits.
 *
 * Each <op>_<isa>.c passes its three vector loops; this driver is inlined into
 * each with them.  The chunk buffers are on the stack (2 x FV_MAXPOOL_S8_SPAN
 * bytes); a window wider than a chunk (never in practice) takes the direct loop. */
#ifndef FV_MAXPOOL_S8_H
#define FV_MAXPOOL_S8_H

#include <string.h>

#include "ukernels.h"

#define FV_MAXPOOL_S8_SPAN 2048  /* input columns per chunk */

/* y[i] = max(a[i], b[i], c[i]) for i < n (y may be a) */
typedef void fv_max3_s8_fn(const int8_t *a, const int8_t *b, const int8_t *c, int8_t *y, int n);
/* y[j] = max(x[j], ..., x[j + k - 1]) for j < n (k >= 1; x holds n + k - 1) */
typedef void fv_window_max_s8_fn(const int8_t *x, int k, int8_t *y, int n);
/* y[j] = x[2 j] for j < n */
typedef void fv_evens_s8_fn(const int8_t *x, int8_t *y, int n);

static inline int8_t fv_max_s8(int8_t a, int8_t b) { return a > b ? a : b; }

/* The three loops in plain C from element i on: the scalar variant, and the
 * vector variants' tails */
static inline void fv_max3_s8_from(int i, const int8_t *a, const int8_t *b, const int8_t *c, int8_t *y, int n) {
  for (; i < n; i++) y[i] = fv_max_s8(fv_max_s8(a[i], b[i]), c[i]);
}
static inline void fv_window_max_s8_from(int j, const int8_t *x, int k, int8_t *y, int n) {
  for (; j < n; j++) {
    int8_t m = x[j];
    for (int i = 1; i < k; i++) m = fv_max_s8(m, x[j + i]);
    y[j] = m;
  }
}
static inline void fv_evens_s8_from(int j, const int8_t *x, int8_t *y, int n) {
  for (; j < n; j++) y[j] = x[2 * j];
}

/* The reference's loop over a clipped window: output rows [r0, r1) of c * out_h. */
static inline void fv_maxpool_s8_direct(const fv_pool2d_params *p, const int8_t *x, int8_t *y, int r0, int r1) {
  for (int r = r0; r < r1; r++) {
    const int c = r / p->out_h, oy = r % p->out_h;
    const int8_t *xc = x + (size_t)c * p->in_h * p->in_w;
    const int iy0 = oy * p->stride_h - p->pad_top;
    for (int ox = 0; ox < p->out_w; ox++) {
      const int ix0 = ox * p->stride_w - p->pad_left;
      int8_t best = -128;
      for (int iy = iy0 < 0 ? 0 : iy0; iy < iy0 + p->k_h && iy < p->in_h; iy++)
        for (int ix = ix0 < 0 ? 0 : ix0; ix < ix0 + p->k_w && ix < p->in_w; ix++)
          best = fv_max_s8(best, xc[(size_t)iy * p->in_w + ix]);
      y[(size_t)r * p->out_w + ox] = best;
    }
  }
}

/* col[0, len) = the max of input columns [a, a + len) over rows [iy0, iy1) of
 * plane xc, -128 outside the input */
static inline __attribute__((always_inline)) void fv_maxpool_s8_columns(fv_max3_s8_fn *max3, const fv_pool2d_params *p,
                                                                        const int8_t *xc, int iy0, int iy1, int a,
                                                                        int len, int8_t *col) {
  const int lo = a < 0 ? (-a < len ? -a : len) : 0, hi = a + len > p->in_w ? (p->in_w - a > lo ? p->in_w - a : lo) : len;
  if (iy0 >= iy1 || lo == hi) {
    memset(col, -128, (size_t)len);
    return;
  }
  memset(col, -128, (size_t)lo);
  memset(col + hi, -128, (size_t)(len - hi));
  const int8_t *row = xc + (size_t)iy0 * p->in_w + a + lo;
  const size_t w = (size_t)p->in_w;
  const int n = hi - lo, rows = iy1 - iy0;
  max3(row, row + (rows > 1 ? w : 0), row + (rows > 2 ? 2 * w : 0), col + lo, n);
  for (int k = 3; k < rows; k += 2)
    max3(col + lo, row + k * w, row + (k + 1 < rows ? k + 1 : k) * w, col + lo, n);
}

static inline __attribute__((always_inline)) void fv_maxpool_s8_with(fv_max3_s8_fn *max3, fv_window_max_s8_fn *wmax,
                                                                     fv_evens_s8_fn *evens, const fv_pool2d_params *p,
                                                                     const int8_t *x, int8_t *y, int r0, int r1) {
  const int kw = p->k_w, sw = p->stride_w;
  if (kw > FV_MAXPOOL_S8_SPAN) {
    fv_maxpool_s8_direct(p, x, y, r0, r1);
    return;
  }
  int8_t col[FV_MAXPOOL_S8_SPAN], win[FV_MAXPOOL_S8_SPAN];
  const int per = (FV_MAXPOOL_S8_SPAN - kw) / sw + 1;  /* outputs per chunk: (per - 1) sw + kw <= SPAN */
  for (int r = r0; r < r1; r++) {
    const int c = r / p->out_h, oy = r % p->out_h;
    const int8_t *xc = x + (size_t)c * p->in_h * p->in_w;
    int8_t *yr = y + (size_t)r * p->out_w;
    int iy0 = oy * p->stride_h - p->pad_top, iy1 = iy0 + p->k_h;
    iy0 = iy0 < 0 ? 0 : iy0;
    iy1 = iy1 > p->in_h ? p->in_h : iy1;
    for (int ox0 = 0; ox0 < p->out_w; ox0 += per) {
      const int n = p->out_w - ox0 < per ? p->out_w - ox0 : per, span = (n - 1) * sw + 1;
      fv_maxpool_s8_columns(max3, p, xc, iy0, iy1, ox0 * sw - p->pad_left, span - 1 + kw, col);
      if (sw == 1) {
        wmax(col, kw, yr + ox0, n);
        continue;
      }
      wmax(col, kw, win, span);  /* every window start, then every sw-th */
      if (sw == 2) evens(win, yr + ox0, n);
      else
        for (int j = 0; j < n; j++) yr[ox0 + j] = win[j * sw];
    }
  }
}

#endif
