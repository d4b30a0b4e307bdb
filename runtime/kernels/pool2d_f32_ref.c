#include <math.h>

#include "fovea/fp16.h"
#include "fovea/kernels.h"

/* One loop for both storages (f16: binary16 bits, widened on load, rounded
 * once on store); inlined into each entry point with f16 a constant. */
static inline __attribute__((always_inline)) void pool_any(const fv_pool2d_params *p, const void *xv,
                                                           fv_rows_view xr, void *yv, fv_rows_view yr, int oy0,
                                                           int oy1, const int f16) {
  for (int c = 0; c < p->c; c++) {
    /* row iy of channel c at xc + (iy - xr.row0) * in_w: iy only ever inside [0, in_h) */
    const ptrdiff_t xc = ((ptrdiff_t)c * xr.rows - xr.row0) * p->in_w;
    for (int oy = oy0; oy < oy1; oy++)
      for (int ox = 0; ox < p->out_w; ox++) {
        float best = -INFINITY, sum = 0.0f;
        int cells = 0;
        for (int ky = 0; ky < p->k_h; ky++) {
          int iy = oy * p->stride_h - p->pad_top + ky;
          for (int kx = 0; kx < p->k_w; kx++) {
            int ix = ox * p->stride_w - p->pad_left + kx;
            int inside = iy >= 0 && iy < p->in_h && ix >= 0 && ix < p->in_w;
            /* ONNX/PyTorch: padding counts only up to the padded input's edge */
            if (!inside) {
              if (iy < p->in_h + p->pad_top && ix < p->in_w + p->pad_left && p->count_include_pad)
                cells++;
              continue;
            }
            const size_t xi = (size_t)(xc + (ptrdiff_t)iy * p->in_w + ix);
            float v = f16 ? fv_f16_widen(((const uint16_t *)xv)[xi]) : ((const float *)xv)[xi];
            if (v > best || isnan(v)) best = v;
            sum += v;
            cells++;
          }
        }
        const float v = p->kind == FV_POOL_MAX ? best : sum / (float)(cells ? cells : 1);
        const size_t yi = ((size_t)c * yr.rows + (size_t)(oy - yr.row0)) * p->out_w + ox;
        if (f16) ((uint16_t *)yv)[yi] = fv_f16_narrow(v);
        else ((float *)yv)[yi] = v;
      }
  }
}

void fv_pool2d_f32_ref(const fv_pool2d_params *p, const float *x, float *y) {
  pool_any(p, x, (fv_rows_view){0, p->in_h}, y, (fv_rows_view){0, p->out_h}, 0, p->out_h, 0);
}
void fv_pool2d_f16_ref(const fv_pool2d_params *p, const uint16_t *x, uint16_t *y) {
  pool_any(p, x, (fv_rows_view){0, p->in_h}, y, (fv_rows_view){0, p->out_h}, 0, p->out_h, 1);
}
void fv_pool2d_f32_rows_ref(const fv_pool2d_params *p, const float *x, fv_rows_view xv, float *y, fv_rows_view yv,
                            int oy0, int oy1) {
  pool_any(p, x, xv, y, yv, oy0, oy1, 0);
}
void fv_pool2d_f16_rows_ref(const fv_pool2d_params *p, const uint16_t *x, fv_rows_view xv, uint16_t *y,
                            fv_rows_view yv, int oy0, int oy1) {
  pool_any(p, x, xv, y, yv, oy0, oy1, 1);
}
