#include "fovea/kernels.h"

/* One definition of the loop nest for both accumulator types. */
#define CONV2D_REF(NAME, ACC)                                                           \
  void NAME(const fv_conv2d_params *p, const float *x, const float *w, const float *bias, \
            float *y) {                                                                 \
    const size_t in_plane = (size_t)p->in_h * p->in_w;                                  \
    for (int oc = 0; oc < p->out_c; oc++)                                               \
      for (int oy = 0; oy < p->out_h; oy++)                                             \
        for (int ox = 0; ox < p->out_w; ox++) {                                         \
          ACC acc = bias ? bias[oc] : 0;                                                \
          for (int ic = 0; ic < p->in_c; ic++) {                                        \
            const float *xc = x + ic * in_plane;                                        \
            const float *wk = w + ((size_t)oc * p->in_c + ic) * p->k_h * p->k_w;        \
            for (int ky = 0; ky < p->k_h; ky++) {                                       \
              int iy = oy * p->stride_h - p->pad_top + ky * p->dil_h;                   \
              if (iy < 0 || iy >= p->in_h) continue;                                    \
              for (int kx = 0; kx < p->k_w; kx++) {                                     \
                int ix = ox * p->stride_w - p->pad_left + kx * p->dil_w;                \
                if (ix < 0 || ix >= p->in_w) continue;                                  \
                acc += (ACC)xc[(size_t)iy * p->in_w + ix] * wk[ky * p->k_w + kx];       \
              }                                                                         \
            }                                                                           \
          }                                                                             \
          y[((size_t)oc * p->out_h + oy) * p->out_w + ox] = fv_unary_f32(p->act, (float)acc); \
        }                                                                               \
  }

CONV2D_REF(fv_conv2d_f32_ref, float)
CONV2D_REF(fv_conv2d_f32_acc64_ref, double)
