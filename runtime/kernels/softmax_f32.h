/* Softmax over one axis of a tensor seen as [outer][n][inner]: for each
 * (o, i), y[o][k][i] = exp(x[o][k][i] - max_k) / sum_k exp(x[o][k][i] - max_k).
 * Over the channels of NCHW, outer = N, n = C, inner = H * W.  Kept out of
 * fovea/kernels.h, which every generated model carries a copy of: only a
 * model with a Softmax copies this header (codegen/emit_files.c). */
#ifndef FV_SOFTMAX_F32_H
#define FV_SOFTMAX_F32_H

#include <stdint.h>

void fv_softmax_f32_ref(const float *x, int64_t outer, int64_t n, int64_t inner, float *y);
/* binary16 x and y: the fp32 kernel on the widened values, each output
 * rounded once (docs/numerics.md), as the interpreter rounds fp32's. */
void fv_softmax_f16_ref(const uint16_t *x, int64_t outer, int64_t n, int64_t inner, uint16_t *y);

#endif
