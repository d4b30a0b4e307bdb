#include "conv_geometry.h"
#include "fovea/kernels.h"

/* Output elements accumulated together: bounded stack, no allocation. */
#define CHUNK 2048

/* acc = bias + sum of w * (x - in_zp) over the taps inside the input; integer
 * sums are exact, so the tap-major loop order changes nothing. */
void fv_conv2d_s8_ref(const fv_conv2d_s8_params *p, const int8_t *x, const int8_t *w, int8_t *y) {
  const fv_conv2d_params *g = &p->geom;
  const size_t in_plane = (size_t)g->in_h * g->in_w;
  const int rows_per_chunk = g->out_w <= CHUNK ? CHUNK / g->out_w : 1;
  int32_t acc[CHUNK];
  for (int oc = 0; oc < g->out_c; oc++)
    for (int r0 = 0; r0 < g->out_h; r0 += rows_per_chunk) {
      const int r1 = r0 + rows_per_chunk < g->out_h ? r0 + rows_per_chunk : g->out_h;
      for (int col0 = 0; col0 < g->out_w; col0 += CHUNK) {
        const int col1 = col0 + CHUNK < g->out_w ? col0 + CHUNK : g->out_w, width = col1 - col0;
        for (int i = 0; i < (r1 - r0) * width; i++) acc[i] = p->bias[oc];
        for (int ic = 0; ic < g->in_c; ic++) {
          const int8_t *xc = x + ic * in_plane;
          const int8_t *wk = w + ((size_t)oc * g->in_c + ic) * g->k_h * g->k_w;
          for (int ky = 0; ky < g->k_h; ky++) {
            int y0, y1;
            fv_conv_valid_range(g->out_h, g->in_h, g->stride_h, ky * g->dil_h - g->pad_top, &y0, &y1);
            y0 = y0 > r0 ? y0 : r0;
            y1 = y1 < r1 ? y1 : r1;
            for (int kx = 0; kx < g->k_w; kx++) {
              int x0, x1, off = kx * g->dil_w - g->pad_left;
              fv_conv_valid_range(g->out_w, g->in_w, g->stride_w, off, &x0, &x1);
              x0 = x0 > col0 ? x0 : col0;
              x1 = x1 < col1 ? x1 : col1;
              const int32_t wv = wk[ky * g->k_w + kx];
              for (int oy = y0; oy < y1; oy++) {
                const int8_t *xr = xc + (size_t)(oy * g->stride_h + ky * g->dil_h - g->pad_top) * g->in_w + off;
                int32_t *ar = acc + (oy - r0) * width - col0;
                for (int ox = x0; ox < x1; ox++) ar[ox] += wv * ((int32_t)xr[ox * g->stride_w] - p->in_zp);
              }
            }
          }
        }
        for (int oy = r0; oy < r1; oy++)
          for (int ox = col0; ox < col1; ox++) {
            int32_t a = acc[(oy - r0) * width + ox - col0];
            fv_requant rq = a >= 0 ? p->rq_pos[oc] : p->rq_neg[oc];
            y[((size_t)oc * g->out_h + oy) * g->out_w + ox] =
                fv_clamp_s8(p->out_zp + fv_requantize(a, rq), p->out_min, p->out_max);
          }
      }
    }
}
