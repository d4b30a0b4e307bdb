/* A node's kernel parameter records (fovea/kernels.h), built in one place for
 * the interpreters (quant/interp.c) and the generator (codegen/emit_*.c), so
 * that what runs on the host and what is written into model.c agree. */
#ifndef FV_CODEGEN_NODE_PARAMS_H
#define FV_CODEGEN_NODE_PARAMS_H

#include "../runtime/kernels/kernel_apply.h"
#include "ir.h"

/* Conv n over its whole input and output (4-D NCHW), with its fused activation. */
void fv_node_conv_params(const fv_graph *g, const fv_node *n, fv_conv2d_params *p);
/* An int8 Conv n (lowered: n->s8): its geometry as above, with the zero points,
 * output bounds and requantization arrays of its int8 lowering. */
void fv_node_conv_s8_params(const fv_graph *g, const fv_node *n, fv_conv2d_s8_params *p);
/* MaxPool / AveragePool n from input dims xd to output dims yd (fv_tensor_dims4;
 * a band passes its own rows). */
void fv_node_pool_params(const fv_node *n, const int64_t xd[4], const int64_t yd[4], fv_pool2d_params *p);
/* Resize / Upsample n from xd to yd, as fv_node_pool_params. */
void fv_node_resize_params(const fv_node *n, const int64_t xd[4], const int64_t yd[4], fv_resize_params *p);

/* Whether a nearest Resize is an exact 2x upsampling (every source index i / 2):
 * where the emitter and the interpreter call the resize2x_s8 kernels. */
int fv_resize_is_2x(const fv_resize_params *p);

/* Softmax n as [outer][len][inner] over its axis (shape inference made it
 * non-negative): from opset 13 the axis alone, before it the axis and all
 * dims after it, flattened (ONNX's two definitions). */
void fv_node_softmax_bounds(const fv_graph *g, const fv_node *n, int64_t *outer, int64_t *len, int64_t *inner);

/* KernelApply n over its whole image: channels, window, rows and columns. */
void fv_node_kernel_apply_params(const fv_graph *g, const fv_node *n, fv_kernel_apply_params *p);

#endif
