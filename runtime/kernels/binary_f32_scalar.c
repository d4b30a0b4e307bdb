/* fp32 binary operators of the input and output stages, portable C: the
 * reference's per-element operations with the operator switch and the
 * broadcast out of the loop (bit-identical: the same IEEE operation per element). */
#include <math.h>

#include "ukernels.h"

#define LOOP(EXPR)                                                                                  \
  do {                                                                                              \
    if (sa && sb)                                                                                   \
      for (size_t i = 0; i < n; i++) { const float u = a[i], v = b[i]; y[i] = (EXPR); }            \
    else if (sa)                                                                                    \
      for (size_t i = 0; i < n; i++) { const float u = a[i], v = b0; y[i] = (EXPR); }              \
    else if (sb)                                                                                    \
      for (size_t i = 0; i < n; i++) { const float u = a0, v = b[i]; y[i] = (EXPR); }              \
    else                                                                                            \
      for (size_t i = 0; i < n; i++) { const float u = a0, v = b0; y[i] = (EXPR); }                \
  } while (0)

void fv_binary_f32_scalar(fv_binary_op op, const float *a, int a_step, const float *b, int b_step, float *y, size_t n) {
  if (n == 0) return;  /* an empty band may pass pointers past its buffer: read nothing */
  const int sa = a_step != 0, sb = b_step != 0;
  const float a0 = a[0], b0 = b[0];
  switch (op) {
  case FV_BINARY_ADD: LOOP(u + v); break;
  case FV_BINARY_SUB: LOOP(u - v); break;
  case FV_BINARY_MUL: LOOP(u * v); break;
  case FV_BINARY_DIV: LOOP(u / v); break;
  case FV_BINARY_MAX: LOOP(u > v || isnan(u) ? u : v); break;
  case FV_BINARY_MIN: LOOP(u < v || isnan(u) ? u : v); break;
  case FV_BINARY_POW: LOOP(powf(u, v)); break;
  }
}
