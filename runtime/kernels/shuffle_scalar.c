/* Pixel (un)shuffle, portable C: the reference's loops with the element copied
 * as a typed load and store (the reference calls memcpy per element with a
 * runtime size).  Same bytes as fv_space_to_depth_ref / fv_depth_to_space_ref
 * for every element size; sizes other than 1, 2, 4 and 8 run the reference. */

#include "ukernels.h"

static size_t shuffled(fv_shuffle_order order, int block, int c, int channels, int by, int bx) {
  return order == FV_SHUFFLE_DCR ? (size_t)(by * block + bx) * channels + c : (size_t)c * block * block + by * block + bx;
}

#define S2D(T)                                                                                           \
  do {                                                                                                   \
    const T *xb = x;                                                                                     \
    T *yb = y;                                                                                           \
    for (int ic = 0; ic < c; ic++)                                                                       \
      for (int by = 0; by < block; by++)                                                                 \
        for (int bx = 0; bx < block; bx++) {                                                             \
          T *yc = yb + shuffled(order, block, ic, c, by, bx) * oh * ow;                                  \
          for (int oy = 0; oy < oh; oy++) {                                                              \
            const T *xr = xb + ((size_t)ic * h + (size_t)oy * block + by) * w + bx;                      \
            T *yr = yc + (size_t)oy * ow;                                                                \
            for (int ox = 0; ox < ow; ox++) yr[ox] = xr[(size_t)ox * block];                             \
          }                                                                                              \
        }                                                                                                \
  } while (0)

void fv_space_to_depth_scalar(fv_shuffle_order order, int block, int c, int h, int w, size_t elem, const void *x,
                              void *y) {
  const int oh = h / block, ow = w / block;
  switch (elem) {
  case 1: S2D(uint8_t); break;
  case 2: S2D(uint16_t); break;
  case 4: S2D(uint32_t); break;
  case 8: S2D(uint64_t); break;
  default: fv_space_to_depth_ref(order, block, c, h, w, elem, x, y); break;
  }
}

#define D2S(T)                                                                                           \
  do {                                                                                                   \
    const T *xb = x;                                                                                     \
    T *yb = y;                                                                                           \
    for (int c_out = 0; c_out < oc; c_out++)                                                             \
      for (int by = 0; by < block; by++)                                                                 \
        for (int bx = 0; bx < block; bx++) {                                                             \
          const T *xc = xb + shuffled(order, block, c_out, oc, by, bx) * h * w;                          \
          for (int iy = 0; iy < h; iy++) {                                                               \
            T *yr = yb + ((size_t)c_out * h * block + (size_t)iy * block + by) * ow + bx;                \
            const T *xr = xc + (size_t)iy * w;                                                           \
            for (int ix = 0; ix < w; ix++) yr[(size_t)ix * block] = xr[ix];                              \
          }                                                                                              \
        }                                                                                                \
  } while (0)

void fv_depth_to_space_scalar(fv_shuffle_order order, int block, int c, int h, int w, size_t elem, const void *x,
                              void *y) {
  const int oc = c / (block * block), ow = w * block;
  switch (elem) {
  case 1: D2S(uint8_t); break;
  case 2: D2S(uint16_t); break;
  case 4: D2S(uint32_t); break;
  case 8: D2S(uint64_t); break;
  default: fv_depth_to_space_ref(order, block, c, h, w, elem, x, y); break;
  }
}
