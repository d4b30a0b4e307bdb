/* Softmax over one axis of a tensor seen as [outer][n][inner]: for each
 * (o, i), y[o][k][i] = exp(x[o][k][i] - max_k) / sum_k exp(x[o][k][i] - max_k).
 * Over the channels of NCHW, outer = N, n = C, inner = H * W.  Kept out of
 * fovea/kernels.h, which generated code carries verbatim: model.c includes
 * this header when it calls Softmax (docs/adding-an-operator.md). */
#ifndef FV_SOFTMAX_F32_H
#define FV_SOFTMAX_F32_H

#include <stdint.h>

void fv_softmax_f32_ref(const float *x, int64_t outer, int64_t n, int64_t inner, float *y);
/* binary16 storage: the same fp32 operations on the widened values, each
 * output rounded once (docs/numerics.md, fp16). */
void fv_softmax_f16_ref(const uint16_t *x, int64_t outer, int64_t n, int64_t inner, uint16_t *y);

#endif
