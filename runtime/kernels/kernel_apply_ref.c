/* KernelApply reference kernels (kernel_apply.h): fp32, binary16 storage and
 * int8.  The definition the SIMD twins and generated code reproduce. */
#include "kernel_apply.h"

#include "fovea/fp16.h"

/* One loop for fp32 and binary16 storage (f16: elements are uint16_t). */
static void apply_any(const fv_kernel_apply_params *p, const void *x, fv_rows_view xv, const void *w, fv_rows_view wv,
                      void *y, fv_rows_view yv, int oy0, int oy1, int f16) {
  const int r = (p->k - 1) / 2, taps = p->k * p->k;
  const size_t xplane = (size_t)xv.rows * p->w, wplane = (size_t)wv.rows * p->w, yplane = (size_t)yv.rows * p->w;
  for (int c = 0; c < p->c; c++)
    for (int oy = oy0; oy < oy1; oy++)
      for (int ox = 0; ox < p->w; ox++) {
        const size_t wo = (size_t)(oy - wv.row0) * p->w + ox;
        float acc = 0.0f;
        for (int j = 0; j < taps; j++) {
          const int iy = fv_kernel_apply_clamp(oy + j / p->k - r, p->h), ix = fv_kernel_apply_clamp(ox + j % p->k - r, p->w);
          const size_t xo = (size_t)c * xplane + (size_t)(iy - xv.row0) * p->w + ix, wi = (size_t)j * wplane + wo;
          const float wj = f16 ? fv_f16_widen(((const uint16_t *)w)[wi]) : ((const float *)w)[wi];
          const float xj = f16 ? fv_f16_widen(((const uint16_t *)x)[xo]) : ((const float *)x)[xo];
          acc += wj * xj;
        }
        const size_t yo = (size_t)c * yplane + (size_t)(oy - yv.row0) * p->w + ox;
        if (f16) ((uint16_t *)y)[yo] = fv_f16_narrow(acc);
        else ((float *)y)[yo] = acc;
      }
}

void fv_kernel_apply_f32_rows_ref(const fv_kernel_apply_params *p, const float *x, fv_rows_view xv, const float *w,
                                  fv_rows_view wv, float *y, fv_rows_view yv, int oy0, int oy1) {
  apply_any(p, x, xv, w, wv, y, yv, oy0, oy1, 0);
}

void fv_kernel_apply_f16_rows_ref(const fv_kernel_apply_params *p, const uint16_t *x, fv_rows_view xv, const uint16_t *w,
                                  fv_rows_view wv, uint16_t *y, fv_rows_view yv, int oy0, int oy1) {
  apply_any(p, x, xv, w, wv, y, yv, oy0, oy1, 1);
}

void fv_kernel_apply_s8_rows_ref(const fv_kernel_apply_params *p, const fv_mul_s8_params *q, const int8_t *x,
                                 fv_rows_view xv, const int8_t *w, fv_rows_view wv, int8_t *y, fv_rows_view yv, int oy0,
                                 int oy1) {
  const size_t yplane = (size_t)yv.rows * p->w;
  for (int c = 0; c < p->c; c++)
    for (int oy = oy0; oy < oy1; oy++)
      for (int ox = 0; ox < p->w; ox++) {
        const int32_t acc = fv_kernel_apply_s8_acc(p, q, x, xv, w, wv, c, oy, ox);
        y[(size_t)c * yplane + (size_t)(oy - yv.row0) * p->w + ox] =
            fv_requantize_clamp_s8(acc, q->rq, q->out_zp, q->out_min, q->out_max);
      }
}
