/* KernelApply (ai.fovea.KernelApply, issue 14): the filter of a
 * kernel-predicting denoiser.  Per pixel, a k x k filter whose k*k weights
 * the network predicted (already normalised, by a Softmax over the channels)
 * is applied to every channel of the input:
 *
 *   y[c](oy, ox) = sum_j w[j](oy, ox) * x[c](clamp(oy + j / k - r), clamp(ox + j % k - r)),  r = (k - 1) / 2
 *
 * taps j in ascending order, the sum from 0 in the element type's arithmetic
 * (fp32; int32 for int8).  Edge padding: a tap outside the image reads the
 * nearest edge pixel (clamp to [0, h - 1] and [0, w - 1]), so weights that sum
 * to 1 keep a flat image flat up to its borders (docs/numerics.md).
 *
 * x: [c][h][w], w: [k*k][h][w], y: [c][h][w], NCHW planes of one image, each
 * seen through a row view (fv_rows_view): the row forms compute output rows
 * [oy0, oy1) and read the x rows [oy0 - r, oy1 + r) clamped to the image and
 * the w rows [oy0, oy1).  The whole-tensor forms are the row forms over
 * {0, h}.  Kept out of fovea/kernels.h, which generated code carries verbatim
 * (docs/adding-an-operator.md). */
#ifndef FV_KERNEL_APPLY_H
#define FV_KERNEL_APPLY_H

#include <stdint.h>

#include "fovea/fixedpoint.h"
#include "fovea/kernels.h"

#define FV_KERNEL_APPLY_MAX_K 21  /* KPCN's window: 441 taps, |acc| <= 441 * 255 * 255 < 2^25 */

typedef struct fv_kernel_apply_params {
  int c, k, h, w;  /* channels of x and y, window side (odd), image rows and columns */
} fv_kernel_apply_params;

void fv_kernel_apply_f32_rows_ref(const fv_kernel_apply_params *p, const float *x, fv_rows_view xv, const float *w,
                                  fv_rows_view wv, float *y, fv_rows_view yv, int oy0, int oy1);
/* binary16 storage: widened exactly, the fp32 sum above, each output rounded once */
void fv_kernel_apply_f16_rows_ref(const fv_kernel_apply_params *p, const uint16_t *x, fv_rows_view xv, const uint16_t *w,
                                  fv_rows_view wv, uint16_t *y, fv_rows_view yv, int oy0, int oy1);
/* int8: acc = sum_j (w_q - q->b_zp) * (x_q - q->a_zp) in int32, then
 * clamp(q->out_zp + requant(acc, q->rq), q->out_min, q->out_max) with the
 * value kept in 64 bits (fv_requantize_clamp_s8). */
void fv_kernel_apply_s8_rows_ref(const fv_kernel_apply_params *p, const fv_mul_s8_params *q, const int8_t *x,
                                 fv_rows_view xv, const int8_t *w, fv_rows_view wv, int8_t *y, fv_rows_view yv, int oy0,
                                 int oy1);
/* Bit-exact twins of fv_kernel_apply_s8_rows_ref, 8 pixels per step (AVX2,
 * NEON on AArch64 and armv7; built without their ISA they are the reference). */
void fv_kernel_apply_s8_rows_avx2(const fv_kernel_apply_params *p, const fv_mul_s8_params *q, const int8_t *x,
                                  fv_rows_view xv, const int8_t *w, fv_rows_view wv, int8_t *y, fv_rows_view yv, int oy0,
                                  int oy1);
void fv_kernel_apply_s8_rows_neon(const fv_kernel_apply_params *p, const fv_mul_s8_params *q, const int8_t *x,
                                  fv_rows_view xv, const int8_t *w, fv_rows_view wv, int8_t *y, fv_rows_view yv, int oy0,
                                  int oy1);

static inline int fv_kernel_apply_clamp(int v, int n) { return v < 0 ? 0 : v >= n ? n - 1 : v; }

/* The int8 accumulator of channel c at output pixel (oy, ox): the one
 * definition the reference and the vector twins' border pixels share. */
static inline int32_t fv_kernel_apply_s8_acc(const fv_kernel_apply_params *p, const fv_mul_s8_params *q, const int8_t *x,
                                             fv_rows_view xv, const int8_t *w, fv_rows_view wv, int c, int oy, int ox) {
  const int r = (p->k - 1) / 2;
  const size_t xplane = (size_t)xv.rows * p->w, wplane = (size_t)wv.rows * p->w;
  const int8_t *xc = x + (size_t)c * xplane, *wp = w + (size_t)(oy - wv.row0) * p->w + ox;
  int32_t acc = 0;
  for (int j = 0; j < p->k * p->k; j++) {
    const int iy = fv_kernel_apply_clamp(oy + j / p->k - r, p->h), ix = fv_kernel_apply_clamp(ox + j % p->k - r, p->w);
    acc += (wp[(size_t)j * wplane] - q->b_zp) * (xc[(size_t)(iy - xv.row0) * p->w + ix] - q->a_zp);
  }
  return acc;
}

/* The k input rows that output row oy of channel c reads, clamped to the image. */
static inline void fv_kernel_apply_x_rows(const fv_kernel_apply_params *p, const int8_t *x, fv_rows_view xv, int c, int oy,
                                          const int8_t *rows[FV_KERNEL_APPLY_MAX_K]) {
  const int r = (p->k - 1) / 2;
  for (int dy = 0; dy < p->k; dy++)
    rows[dy] = x + (size_t)c * xv.rows * p->w + (size_t)(fv_kernel_apply_clamp(oy + dy - r, p->h) - xv.row0) * p->w;
}

/* The reference's output at (c, oy, ox): the twins' edge pixels. */
static inline int8_t fv_kernel_apply_s8_pixel(const fv_kernel_apply_params *p, const fv_mul_s8_params *q, const int8_t *x,
                                              fv_rows_view xv, const int8_t *w, fv_rows_view wv, int c, int oy, int ox) {
  return fv_requantize_clamp_s8(fv_kernel_apply_s8_acc(p, q, x, xv, w, wv, c, oy, ox), q->rq, q->out_zp, q->out_min,
                                q->out_max);
}

/* The twins' row loop: pixels [r, end) of each output row come from the
 * vector code `row` (end: where it stopped, a multiple of 8 past r), the rest
 * from fv_kernel_apply_s8_pixel. */
typedef int (*fv_kernel_apply_row_fn)(const fv_kernel_apply_params *p, const fv_mul_s8_params *q, const int8_t *x,
                                      fv_rows_view xv, const int8_t *w, fv_rows_view wv, int8_t *yrow, int c, int oy);
static inline void fv_kernel_apply_s8_rows_with(fv_kernel_apply_row_fn row, const fv_kernel_apply_params *p,
                                                const fv_mul_s8_params *q, const int8_t *x, fv_rows_view xv,
                                                const int8_t *w, fv_rows_view wv, int8_t *y, fv_rows_view yv, int oy0,
                                                int oy1) {
  const int r = (p->k - 1) / 2;
  for (int c = 0; c < p->c; c++)
    for (int oy = oy0; oy < oy1; oy++) {
      int8_t *yrow = y + (size_t)c * yv.rows * p->w + (size_t)(oy - yv.row0) * p->w;
      const int end = row(p, q, x, xv, w, wv, yrow, c, oy);
      for (int ox = 0; ox < p->w; ox++)
        if (ox < r || ox >= end) yrow[ox] = fv_kernel_apply_s8_pixel(p, q, x, xv, w, wv, c, oy, ox);
    }
}

#endif
