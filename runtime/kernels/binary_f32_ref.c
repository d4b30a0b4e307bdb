#include <math.h>

#include "fovea/fp16.h"
#include "fovea/kernels.h"

static float apply(fv_binary_op op, float a, float b) {
  switch (op) {
  case FV_BINARY_ADD: return a + b;
  case FV_BINARY_SUB: return a - b;
  case FV_BINARY_MUL: return a * b;
  case FV_BINARY_DIV: return a / b;
  case FV_BINARY_MAX: return a > b || isnan(a) ? a : b;
  case FV_BINARY_MIN: return a < b || isnan(a) ? a : b;
  case FV_BINARY_POW: return powf(a, b);
  }
  return a;
}

/* Stride 0 along a broadcast dimension reads the same element again. */
static void broadcast_strides(const int64_t d[4], int64_t s[4]) {
  int64_t stride = 1;
  for (int i = 3; i >= 0; i--) {
    s[i] = d[i] == 1 ? 0 : stride;
    stride *= d[i];
  }
}

static int same_dims(const int64_t a[4], const int64_t b[4]) {
  return a[0] == b[0] && a[1] == b[1] && a[2] == b[2] && a[3] == b[3];
}

void fv_binary_f32_ref(fv_binary_op op, const float *a, const int64_t a_dims[4],
                       const float *b, const int64_t b_dims[4], float *y,
                       const int64_t y_dims[4]) {
  /* the common cases without index arithmetic: the same values either way */
  if (same_dims(a_dims, y_dims) && (same_dims(b_dims, y_dims) || (b_dims[0] * b_dims[1] * b_dims[2] * b_dims[3] == 1))) {
    size_t n = (size_t)(y_dims[0] * y_dims[1] * y_dims[2] * y_dims[3]);
    int scalar = !same_dims(b_dims, y_dims);
    for (size_t i = 0; i < n; i++) y[i] = apply(op, a[i], b[scalar ? 0 : i]);
    return;
  }
  int64_t sa[4], sb[4];
  broadcast_strides(a_dims, sa);
  broadcast_strides(b_dims, sb);
  size_t k = 0;
  for (int64_t i0 = 0; i0 < y_dims[0]; i0++)
    for (int64_t i1 = 0; i1 < y_dims[1]; i1++)
      for (int64_t i2 = 0; i2 < y_dims[2]; i2++)
        for (int64_t i3 = 0; i3 < y_dims[3]; i3++) {
          int64_t ia = i0 * sa[0] + i1 * sa[1] + i2 * sa[2] + i3 * sa[3];
          int64_t ib = i0 * sb[0] + i1 * sb[1] + i2 * sb[2] + i3 * sb[3];
          y[k++] = apply(op, a[ia], b[ib]);
        }
}

float fv_binary_f32(fv_binary_op op, float a, float b) { return apply(op, a, b); }

/* The same loops over binary16 storage: widen, apply in fp32, round once. */
void fv_binary_f16_ref(fv_binary_op op, const uint16_t *a, const int64_t a_dims[4], const uint16_t *b,
                       const int64_t b_dims[4], uint16_t *y, const int64_t y_dims[4]) {
  if (same_dims(a_dims, y_dims) && (same_dims(b_dims, y_dims) || (b_dims[0] * b_dims[1] * b_dims[2] * b_dims[3] == 1))) {
    size_t n = (size_t)(y_dims[0] * y_dims[1] * y_dims[2] * y_dims[3]);
    int scalar = !same_dims(b_dims, y_dims);
    for (size_t i = 0; i < n; i++) y[i] = fv_f16_narrow(apply(op, fv_f16_widen(a[i]), fv_f16_widen(b[scalar ? 0 : i])));
    return;
  }
  int64_t sa[4], sb[4];
  broadcast_strides(a_dims, sa);
  broadcast_strides(b_dims, sb);
  size_t k = 0;
  for (int64_t i0 = 0; i0 < y_dims[0]; i0++)
    for (int64_t i1 = 0; i1 < y_dims[1]; i1++)
      for (int64_t i2 = 0; i2 < y_dims[2]; i2++)
        for (int64_t i3 = 0; i3 < y_dims[3]; i3++) {
          int64_t ia = i0 * sa[0] + i1 * sa[1] + i2 * sa[2] + i3 * sa[3];
          int64_t ib = i0 * sb[0] + i1 * sb[1] + i2 * sb[2] + i3 * sb[3];
          y[k++] = fv_f16_narrow(apply(op, fv_f16_widen(a[ia]), fv_f16_widen(b[ib])));
        }
}
