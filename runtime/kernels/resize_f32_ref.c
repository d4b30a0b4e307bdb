#include <math.h>
#include <string.h>

#include "fovea/fp16.h"
#include "fovea/kernels.h"

/* Source coordinate of output index i, as ONNX Resize defines it. */
static float source_coord(fv_resize_coord mode, int i, int in_len, int out_len, float scale) {
  switch (mode) {
  case FV_COORD_HALF_PIXEL: return ((float)i + 0.5f) / scale - 0.5f;
  case FV_COORD_PYTORCH_HALF_PIXEL: return out_len > 1 ? ((float)i + 0.5f) / scale - 0.5f : 0.0f;
  case FV_COORD_ALIGN_CORNERS:
    return out_len > 1 ? (float)i * (float)(in_len - 1) / (float)(out_len - 1) : 0.0f;
  case FV_COORD_ASYMMETRIC: return (float)i / scale;
  case FV_COORD_TF_HALF_PIXEL_FOR_NN: return ((float)i + 0.5f) / scale;
  }
  return 0.0f;
}

static int nearest_index(fv_resize_nearest mode, float s, int len);

int fv_resize_nearest_source(const fv_resize_params *p, int i, int in_len, int out_len, float scale) {
  return nearest_index(p->nearest, source_coord(p->coord, i, in_len, out_len, scale), in_len);
}

/* Columns are mapped once per chunk of this many outputs (bounded stack). */
#define NEAREST_CHUNK 1024

void fv_resize_nearest_rows_ref(const fv_resize_params *p, size_t elem, const void *x, fv_rows_view xv, void *y,
                                fv_rows_view yv, int oy0, int oy1) {
  int src[NEAREST_CHUNK];
  for (int x0 = 0; x0 < p->out_w; x0 += NEAREST_CHUNK) {
    const int x1 = x0 + NEAREST_CHUNK < p->out_w ? x0 + NEAREST_CHUNK : p->out_w;
    for (int ox = x0; ox < x1; ox++) src[ox - x0] = fv_resize_nearest_source(p, ox, p->in_w, p->out_w, p->scale_w);
    for (int c = 0; c < p->c; c++) {
      const char *xc = (const char *)x + (size_t)c * xv.rows * p->in_w * elem;
      for (int oy = oy0; oy < oy1; oy++) {
        const int iy = fv_resize_nearest_source(p, oy, p->in_h, p->out_h, p->scale_h);
        const char *row = xc + (size_t)(iy - xv.row0) * p->in_w * elem;
        char *yr = (char *)y + (((size_t)c * yv.rows + (size_t)(oy - yv.row0)) * p->out_w + x0) * elem;
        if (elem == 1)
          for (int ox = x0; ox < x1; ox++) yr[ox - x0] = row[src[ox - x0]];
        else if (elem == 2)  /* binary16 */
          for (int ox = x0; ox < x1; ox++) memcpy(yr + (size_t)(ox - x0) * 2, row + (size_t)src[ox - x0] * 2, 2);
        else if (elem == 4)
          for (int ox = x0; ox < x1; ox++) memcpy(yr + (size_t)(ox - x0) * 4, row + (size_t)src[ox - x0] * 4, 4);
        else
          for (int ox = x0; ox < x1; ox++) memcpy(yr + (size_t)(ox - x0) * elem, row + (size_t)src[ox - x0] * elem, elem);
      }
    }
  }
}

void fv_resize_nearest_ref(const fv_resize_params *p, size_t elem, const void *x, void *y) {
  fv_resize_nearest_rows_ref(p, elem, x, (fv_rows_view){0, p->in_h}, y, (fv_rows_view){0, p->out_h}, 0, p->out_h);
}

static int nearest_index(fv_resize_nearest mode, float s, int len) {
  float r;
  switch (mode) {
  case FV_NEAREST_FLOOR: r = floorf(s); break;
  case FV_NEAREST_CEIL: r = ceilf(s); break;
  case FV_NEAREST_ROUND_PREFER_CEIL: r = floorf(s + 0.5f); break;
  default: r = s - floorf(s) == 0.5f ? floorf(s) : roundf(s); break;
  }
  int k = (int)r;
  return k < 0 ? 0 : (k >= len ? len - 1 : k);
}

typedef struct tap { int i0, i1; float frac; } tap;

static tap linear_tap(float s, int len) {
  if (s < 0.0f) s = 0.0f;
  if (s > (float)(len - 1)) s = (float)(len - 1);
  tap t = {(int)s, 0, 0.0f};
  t.i1 = t.i0 + 1 < len ? t.i0 + 1 : t.i0;
  t.frac = s - (float)t.i0;
  return t;
}

/* One loop for both storages (f16: binary16 bits, widened on load, rounded
 * once on store); inlined into each entry point with f16 a constant. */
static inline __attribute__((always_inline)) float load(const void *x, size_t i, const int f16) {
  return f16 ? fv_f16_widen(((const uint16_t *)x)[i]) : ((const float *)x)[i];
}

static inline __attribute__((always_inline)) void resize_any(const fv_resize_params *p, const void *x, void *y,
                                                             const int f16) {
  for (int c = 0; c < p->c; c++) {
    const size_t xc = (size_t)c * p->in_h * p->in_w;
    const size_t yc = (size_t)c * p->out_h * p->out_w;
    for (int oy = 0; oy < p->out_h; oy++) {
      float sy = source_coord(p->coord, oy, p->in_h, p->out_h, p->scale_h);
      for (int ox = 0; ox < p->out_w; ox++) {
        float sx = source_coord(p->coord, ox, p->in_w, p->out_w, p->scale_w);
        float v;
        if (p->mode == FV_RESIZE_NEAREST) {
          v = load(x, xc + (size_t)nearest_index(p->nearest, sy, p->in_h) * p->in_w + nearest_index(p->nearest, sx, p->in_w), f16);
        } else {
          tap ty = linear_tap(sy, p->in_h), tx = linear_tap(sx, p->in_w);
          const size_t r0 = xc + (size_t)ty.i0 * p->in_w, r1 = xc + (size_t)ty.i1 * p->in_w;
          const float a0 = load(x, r0 + tx.i0, f16), a1 = load(x, r0 + tx.i1, f16);
          const float b0 = load(x, r1 + tx.i0, f16), b1 = load(x, r1 + tx.i1, f16);
          float top = a0 + (a1 - a0) * tx.frac;
          float bottom = b0 + (b1 - b0) * tx.frac;
          v = top + (bottom - top) * ty.frac;
        }
        const size_t yi = yc + (size_t)oy * p->out_w + ox;
        if (f16) ((uint16_t *)y)[yi] = fv_f16_narrow(v);
        else ((float *)y)[yi] = v;
      }
    }
  }
}

void fv_resize_f32_ref(const fv_resize_params *p, const float *x, float *y) { resize_any(p, x, y, 0); }
void fv_resize_f16_ref(const fv_resize_params *p, const uint16_t *x, uint16_t *y) { resize_any(p, x, y, 1); }
