#include <stdint.h>
#include <string.h>

#include "fovea/kernels.h"

static size_t shuffled_channel(fv_shuffle_order order, int block, int c, int channels, int by,
                               int bx) {
  return order == FV_SHUFFLE_DCR ? (size_t)(by * block + bx) * channels + c
                                 : (size_t)c * block * block + by * block + bx;
}

static void space_to_depth_bytes(fv_shuffle_order order, int block, int c, int h, int w, size_t elem,
                           const void *x, void *y) {
  const int oh = h / block, ow = w / block;
  const char *xb = x;
  char *yb = y;
  for (int ic = 0; ic < c; ic++)
    for (int by = 0; by < block; by++)
      for (int bx = 0; bx < block; bx++) {
        char *yc = yb + shuffled_channel(order, block, ic, c, by, bx) * oh * ow * elem;
        for (int oy = 0; oy < oh; oy++)
          for (int ox = 0; ox < ow; ox++)
            memcpy(yc + ((size_t)oy * ow + ox) * elem,
                   xb + (((size_t)ic * h + oy * block + by) * w + ox * block + bx) * elem, elem);
      }
}

static void depth_to_space_bytes(fv_shuffle_order order, int block, int c, int h, int w, size_t elem,
                           const void *x, void *y) {
  const int oc = c / (block * block), ow = w * block;
  const char *xb = x;
  char *yb = y;
  for (int c_out = 0; c_out < oc; c_out++)
    for (int by = 0; by < block; by++)
      for (int bx = 0; bx < block; bx++) {
        const char *xc = xb + shuffled_channel(order, block, c_out, oc, by, bx) * h * w * elem;
        for (int iy = 0; iy < h; iy++)
          for (int ix = 0; ix < w; ix++)
            memcpy(yb + (((size_t)c_out * h * block + iy * block + by) * ow + ix * block + bx) * elem,
                   xc + ((size_t)iy * w + ix) * elem, elem);
      }
}

/* The element copied as a typed load and store for 1, 2, 4 and 8 bytes (a
 * memcpy of a runtime size per element is a call); any other size by bytes. */
#define S2D(T)                                                                                           \
  do {                                                                                                   \
    const T *xb = x;                                                                                     \
    T *yb = y;                                                                                           \
    for (int ic = 0; ic < c; ic++)                                                                       \
      for (int by = 0; by < block; by++)                                                                 \
        for (int bx = 0; bx < block; bx++) {                                                             \
          T *yc = yb + shuffled_channel(order, block, ic, c, by, bx) * oh * ow;                          \
          for (int oy = 0; oy < oh; oy++) {                                                              \
            const T *xr = xb + ((size_t)ic * h + (size_t)oy * block + by) * w + bx;                      \
            T *yr = yc + (size_t)oy * ow;                                                                \
            for (int ox = 0; ox < ow; ox++) yr[ox] = xr[(size_t)ox * block];                             \
          }                                                                                              \
        }                                                                                                \
  } while (0)

void fv_space_to_depth_ref(fv_shuffle_order order, int block, int c, int h, int w, size_t elem, const void *x,
                           void *y) {
  const int oh = h / block, ow = w / block;
  switch (elem) {
  case 1: S2D(uint8_t); break;
  case 2: S2D(uint16_t); break;
  case 4: S2D(uint32_t); break;
  case 8: S2D(uint64_t); break;
  default: space_to_depth_bytes(order, block, c, h, w, elem, x, y); break;
  }
}

#define D2S(T)                                                                                           \
  do {                                                                                                   \
    const T *xb = x;                                                                                     \
    T *yb = y;                                                                                           \
    for (int c_out = 0; c_out < oc; c_out++)                                                             \
      for (int by = 0; by < block; by++)                                                                 \
        for (int bx = 0; bx < block; bx++) {                                                             \
          const T *xc = xb + shuffled_channel(order, block, c_out, oc, by, bx) * h * w;                  \
          for (int iy = 0; iy < h; iy++) {                                                               \
            T *yr = yb + ((size_t)c_out * h * block + (size_t)iy * block + by) * ow + bx;                \
            const T *xr = xc + (size_t)iy * w;                                                           \
            for (int ix = 0; ix < w; ix++) yr[(size_t)ix * block] = xr[ix];                              \
          }                                                                                              \
        }                                                                                                \
  } while (0)

void fv_depth_to_space_ref(fv_shuffle_order order, int block, int c, int h, int w, size_t elem, const void *x,
                           void *y) {
  const int oc = c / (block * block), ow = w * block;
  switch (elem) {
  case 1: D2S(uint8_t); break;
  case 2: D2S(uint16_t); break;
  case 4: D2S(uint32_t); break;
  case 8: D2S(uint64_t); break;
  default: depth_to_space_bytes(order, block, c, h, w, elem, x, y); break;
  }
}

void fv_space_to_depth_rows_ref(fv_shuffle_order order, int block, int c, int h, int w, size_t elem, const void *x,
                                fv_rows_view xv, void *y, fv_rows_view yv, int oy0, int oy1) {
  const int ow = w / block;
  (void)h;
  const char *xb = x;
  char *yb = y;
  for (int ic = 0; ic < c; ic++)
    for (int by = 0; by < block; by++)
      for (int bx = 0; bx < block; bx++) {
        char *yc = yb + shuffled_channel(order, block, ic, c, by, bx) * yv.rows * ow * elem;
        for (int oy = oy0; oy < oy1; oy++) {
          const char *xr = xb + (((size_t)ic * xv.rows + (size_t)(oy * block + by - xv.row0)) * w + bx) * elem;
          char *yr = yc + (size_t)(oy - yv.row0) * ow * elem;
          for (int ox = 0; ox < ow; ox++) memcpy(yr + (size_t)ox * elem, xr + (size_t)ox * block * elem, elem);
        }
      }
}

void fv_depth_to_space_rows_ref(fv_shuffle_order order, int block, int c, int h, int w, size_t elem, const void *x,
                                fv_rows_view xv, void *y, fv_rows_view yv, int oy0, int oy1) {
  const int oc = c / (block * block), ow = w * block;
  (void)h;
  const char *xb = x;
  char *yb = y;
  for (int c_out = 0; c_out < oc; c_out++)
    for (int oy = oy0; oy < oy1; oy++) {
      const int iy = oy / block, by = oy % block;
      char *yr = yb + ((size_t)c_out * yv.rows + (size_t)(oy - yv.row0)) * ow * elem;
      for (int bx = 0; bx < block; bx++) {
        const char *xr = xb + (shuffled_channel(order, block, c_out, oc, by, bx) * xv.rows + (size_t)(iy - xv.row0)) * w * elem;
        for (int ix = 0; ix < w; ix++) memcpy(yr + ((size_t)ix * block + bx) * elem, xr + (size_t)ix * elem, elem);
      }
    }
}
