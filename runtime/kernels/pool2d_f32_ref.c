#include <math.h>

#include "fovea/kernels.h"

void fv_pool2d_f32_ref(const fv_pool2d_params *p, const float *x, float *y) {
  for (int c = 0; c < p->c; c++) {
    const float *xc = x + (size_t)c * p->in_h * p->in_w;
    for (int oy = 0; oy < p->out_h; oy++)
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
            float v = xc[(size_t)iy * p->in_w + ix];
            if (v > best || isnan(v)) best = v;
            sum += v;
            cells++;
          }
        }
        y[((size_t)c * p->out_h + oy) * p->out_w + ox] =
            p->kind == FV_POOL_MAX ? best : sum / (float)(cells ? cells : 1);
      }
  }
}
