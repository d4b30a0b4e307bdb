/* Requantization (Concat) and table lookup, portable C.  An int8 input has 256
 * values, so the requantization is a 256-entry table built per call with the
 * reference's arithmetic, then a lookup: bit-exact with fv_requantize_s8_ref. */
#include "ukernels.h"

void fv_lut_s8_scalar(const int8_t table[256], const int8_t *x, int8_t *y, size_t n) {
  for (size_t i = 0; i < n; i++) y[i] = table[x[i] + 128];
}

void fv_requantize_s8_scalar(const int8_t *x, size_t n, int32_t in_zp, fv_requant rq, int32_t out_zp, int8_t *y) {
  int8_t t[256];
  for (int q = -128; q < 128; q++) t[q + 128] = fv_requantize_s8_entry(q, in_zp, rq, out_zp);
  fv_lut_s8_scalar(t, x, y, n);
}
