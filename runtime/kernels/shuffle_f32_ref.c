#include "fovea/kernels.h"

static size_t shuffled_channel(fv_shuffle_order order, int block, int c, int channels, int by,
                               int bx) {
  return order == FV_SHUFFLE_DCR ? (size_t)(by * block + bx) * channels + c
                                 : (size_t)c * block * block + by * block + bx;
}

void fv_space_to_depth_f32_ref(fv_shuffle_order order, int block, int c, int h, int w,
                               const float *x, float *y) {
  const int oh = h / block, ow = w / block;
  for (int ic = 0; ic < c; ic++)
    for (int by = 0; by < block; by++)
      for (int bx = 0; bx < block; bx++) {
        float *yc = y + shuffled_channel(order, block, ic, c, by, bx) * oh * ow;
        for (int oy = 0; oy < oh; oy++)
          for (int ox = 0; ox < ow; ox++)
            yc[(size_t)oy * ow + ox] =
                x[((size_t)ic * h + oy * block + by) * w + ox * block + bx];
      }
}

void fv_depth_to_space_f32_ref(fv_shuffle_order order, int block, int c, int h, int w,
                               const float *x, float *y) {
  const int oc = c / (block * block), ow = w * block;
  for (int c_out = 0; c_out < oc; c_out++)
    for (int by = 0; by < block; by++)
      for (int bx = 0; bx < block; bx++) {
        const float *xc = x + shuffled_channel(order, block, c_out, oc, by, bx) * h * w;
        for (int iy = 0; iy < h; iy++)
          for (int ix = 0; ix < w; ix++)
            y[((size_t)c_out * h * block + iy * block + by) * ow + ix * block + bx] =
                xc[(size_t)iy * w + ix];
      }
}
