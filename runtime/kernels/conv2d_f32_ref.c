#include "conv_geometry.h"
#include "fovea/fp16.h"
#include "fovea/kernels.h"

/* Each output accumulates bias, then taps in (ic, ky, kx) order, in float: the
 * loops run tap-major so the inner loop is a plain row update, but the sum of
 * every output element is formed in exactly that order. */
void fv_conv2d_f32_ref(const fv_conv2d_params *p, const float *x, const float *w, const float *bias,
                       float *y) {
  const size_t in_plane = (size_t)p->in_h * p->in_w, out_plane = (size_t)p->out_h * p->out_w;
  for (int oc = 0; oc < p->out_c; oc++) {
    float *yp = y + oc * out_plane;
    for (size_t i = 0; i < out_plane; i++) yp[i] = bias ? bias[oc] : 0.0f;
    for (int ic = 0; ic < p->in_c; ic++) {
      const float *xc = x + ic * in_plane;
      const float *wk = w + ((size_t)oc * p->in_c + ic) * p->k_h * p->k_w;
      for (int ky = 0; ky < p->k_h; ky++) {
        int y0, y1;
        fv_conv_valid_range(p->out_h, p->in_h, p->stride_h, ky * p->dil_h - p->pad_top, &y0, &y1);
        for (int kx = 0; kx < p->k_w; kx++) {
          int x0, x1, off = kx * p->dil_w - p->pad_left;
          fv_conv_valid_range(p->out_w, p->in_w, p->stride_w, off, &x0, &x1);
          const float wv = wk[ky * p->k_w + kx];
          for (int oy = y0; oy < y1; oy++) {
            const float *xr = xc + (size_t)(oy * p->stride_h + ky * p->dil_h - p->pad_top) * p->in_w + off;
            float *yr = yp + (size_t)oy * p->out_w;
            for (int ox = x0; ox < x1; ox++) yr[ox] += xr[ox * p->stride_w] * wv;
          }
        }
      }
    }
    for (size_t i = 0; i < out_plane; i++) yp[i] = fv_unary_f32(p->act, yp[i]);
  }
}

/* The checking mode: the same sums formed in double, pixel by pixel. */
void fv_conv2d_f32_acc64_ref(const fv_conv2d_params *p, const float *x, const float *w,
                             const float *bias, float *y) {
  const size_t in_plane = (size_t)p->in_h * p->in_w;
  for (int oc = 0; oc < p->out_c; oc++)
    for (int oy = 0; oy < p->out_h; oy++)
      for (int ox = 0; ox < p->out_w; ox++) {
        double acc = bias ? bias[oc] : 0.0;
        for (int ic = 0; ic < p->in_c; ic++) {
          const float *xc = x + ic * in_plane;
          const float *wk = w + ((size_t)oc * p->in_c + ic) * p->k_h * p->k_w;
          for (int ky = 0; ky < p->k_h; ky++) {
            int iy = oy * p->stride_h - p->pad_top + ky * p->dil_h;
            if (iy < 0 || iy >= p->in_h) continue;
            for (int kx = 0; kx < p->k_w; kx++) {
              int ix = ox * p->stride_w - p->pad_left + kx * p->dil_w;
              if (ix >= 0 && ix < p->in_w) acc += (double)xc[(size_t)iy * p->in_w + ix] * wk[ky * p->k_w + kx];
            }
          }
        }
        y[((size_t)oc * p->out_h + oy) * p->out_w + ox] = fv_unary_f32(p->act, (float)acc);
      }
}

static float round_f16(double v) { return fv_f32_from_f16(fv_f16_from_f32((float)v)); }

void fv_conv2d_f16acc_ref(const fv_conv2d_params *p, const float *x, const float *w, const float *bias, float *y) {
  const size_t in_plane = (size_t)p->in_h * p->in_w;
  for (int oc = 0; oc < p->out_c; oc++)
    for (int oy = 0; oy < p->out_h; oy++)
      for (int ox = 0; ox < p->out_w; ox++) {
        float acc = bias ? round_f16(bias[oc]) : 0.0f;
        for (int ic = 0; ic < p->in_c; ic++) {
          const float *xc = x + ic * in_plane;
          const float *wk = w + ((size_t)oc * p->in_c + ic) * p->k_h * p->k_w;
          for (int ky = 0; ky < p->k_h; ky++) {
            int iy = oy * p->stride_h - p->pad_top + ky * p->dil_h;
            if (iy < 0 || iy >= p->in_h) continue;
            for (int kx = 0; kx < p->k_w; kx++) {
              int ix = ox * p->stride_w - p->pad_left + kx * p->dil_w;
              /* one rounding of acc + x*w, formed exactly in double where it fits */
              if (ix >= 0 && ix < p->in_w) acc = round_f16((double)acc + (double)xc[(size_t)iy * p->in_w + ix] * wk[ky * p->k_w + kx]);
            }
          }
        }
        y[((size_t)oc * p->out_h + oy) * p->out_w + ox] = round_f16(fv_unary_f32(p->act, acc));
      }
}
