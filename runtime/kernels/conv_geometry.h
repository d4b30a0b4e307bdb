/* Shared by the convolution reference kernels (internal). */
#ifndef FV_RUNTIME_CONV_GEOMETRY_H
#define FV_RUNTIME_CONV_GEOMETRY_H

/* Output indices o in [*lo, *hi) whose input index o * stride + offset lies in [0, in_len). */
static inline void fv_conv_valid_range(int out_len, int in_len, int stride, int offset, int *lo, int *hi) {
  int a = offset >= 0 ? 0 : (-offset + stride - 1) / stride;
  int b = in_len - offset <= 0 ? 0 : (in_len - offset + stride - 1) / stride;
  *lo = a;
  *hi = b < out_len ? b : out_len;
}

#endif
