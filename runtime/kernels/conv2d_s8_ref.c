#include "fovea/kernels.h"

void fv_conv2d_s8_ref(const fv_conv2d_s8_params *p, const int8_t *x, const int8_t *w, int8_t *y) {
  const fv_conv2d_params *g = &p->geom;
  const size_t in_plane = (size_t)g->in_h * g->in_w;
  for (int oc = 0; oc < g->out_c; oc++)
    for (int oy = 0; oy < g->out_h; oy++)
      for (int ox = 0; ox < g->out_w; ox++) {
        int32_t acc = p->bias[oc];
        for (int ic = 0; ic < g->in_c; ic++) {
          const int8_t *xc = x + ic * in_plane;
          const int8_t *wk = w + ((size_t)oc * g->in_c + ic) * g->k_h * g->k_w;
          for (int ky = 0; ky < g->k_h; ky++) {
            int iy = oy * g->stride_h - g->pad_top + ky * g->dil_h;
            if (iy < 0 || iy >= g->in_h) continue;
            for (int kx = 0; kx < g->k_w; kx++) {
              int ix = ox * g->stride_w - g->pad_left + kx * g->dil_w;
              if (ix >= 0 && ix < g->in_w)
                acc += (int32_t)wk[ky * g->k_w + kx] * ((int32_t)xc[(size_t)iy * g->in_w + ix] - p->in_zp);
            }
          }
        }
        fv_requant rq = acc >= 0 ? p->rq_pos[oc] : p->rq_neg[oc];
        y[((size_t)oc * g->out_h + oy) * g->out_w + ox] =
            fv_clamp_s8(p->out_zp + fv_requantize(acc, rq), p->out_min, p->out_max);
      }
}
