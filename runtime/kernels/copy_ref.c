#include <string.h>

#include "fovea/kernels.h"

void fv_concat_part_ref(const void *x, const int64_t x_dims[4], int axis, int64_t offset,
                        void *y, const int64_t y_dims[4], size_t elem) {
  int64_t outer = 1, inner = 1;
  for (int i = 0; i < axis; i++) outer *= x_dims[i];
  for (int i = axis + 1; i < 4; i++) inner *= x_dims[i];
  const size_t x_run = (size_t)(x_dims[axis] * inner) * elem, y_run = (size_t)(y_dims[axis] * inner) * elem;
  for (int64_t o = 0; o < outer; o++)
    memcpy((char *)y + o * y_run + (size_t)(offset * inner) * elem, (const char *)x + o * x_run, x_run);
}

void fv_slice_ref(const void *x, const int64_t x_dims[4], const int64_t start[4],
                  const int64_t step[4], void *y, const int64_t y_dims[4], size_t elem) {
  char *yb = y;
  for (int64_t i0 = 0; i0 < y_dims[0]; i0++)
    for (int64_t i1 = 0; i1 < y_dims[1]; i1++)
      for (int64_t i2 = 0; i2 < y_dims[2]; i2++) {
        int64_t j0 = start[0] + i0 * step[0], j1 = start[1] + i1 * step[1];
        int64_t j2 = start[2] + i2 * step[2];
        const char *row = (const char *)x + (size_t)(((j0 * x_dims[1] + j1) * x_dims[2] + j2) * x_dims[3]) * elem;
        for (int64_t i3 = 0; i3 < y_dims[3]; i3++, yb += elem)
          memcpy(yb, row + (size_t)(start[3] + i3 * step[3]) * elem, elem);
      }
}

void fv_pad_ref(const void *x, const int64_t x_dims[4], const int64_t before[4],
                const void *value, void *y, const int64_t y_dims[4], size_t elem) {
  char *yb = y;
  for (int64_t i0 = 0; i0 < y_dims[0]; i0++)
    for (int64_t i1 = 0; i1 < y_dims[1]; i1++)
      for (int64_t i2 = 0; i2 < y_dims[2]; i2++)
        for (int64_t i3 = 0; i3 < y_dims[3]; i3++, yb += elem) {
          int64_t j[4] = {i0 - before[0], i1 - before[1], i2 - before[2], i3 - before[3]};
          int inside = 1;
          for (int d = 0; d < 4; d++) inside &= j[d] >= 0 && j[d] < x_dims[d];
          const char *src = inside ? (const char *)x + (size_t)(((j[0] * x_dims[1] + j[1]) * x_dims[2] + j[2]) * x_dims[3] + j[3]) * elem
                                   : (const char *)value;
          memcpy(yb, src, elem);
        }
}
