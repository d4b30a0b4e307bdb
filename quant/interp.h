/* The reference paths: one interpreter of the IR over the runtime's reference
 * kernels, running each node in its precision (fp32, fp16, int8) and
 * converting tensors on the edges between precisions (docs/numerics.md).
 * With every node in fp32 it is the ground truth the others are checked against. */
#ifndef FV_QUANT_INTERP_H
#define FV_QUANT_INTERP_H

#include <stddef.h>

#include "../codegen/ir.h"

/* How convolutions accumulate: fp32 (the reference), fp32 in double (checking),
 * binary16 for fp16 nodes (ARMv8.2 fp16 FMLA, reported separately), fp32 by the
 * optimized fused multiply-add kernels (fast; within the kernels' stated bound
 * of the reference, docs/numerics.md). */
typedef enum fv_precision {
  FV_PRECISION_FP32, FV_PRECISION_FP32_ACC64, FV_PRECISION_F16_ACC16, FV_PRECISION_FP32_FAST
} fv_precision;

/* Called after each node with what it produced, as float (int8 dequantized). */
typedef void (*fv_tensor_hook)(void *user, const fv_graph *g, int node, int tensor, const float *data);

typedef struct fv_interp {
  const fv_graph *g;
  fv_precision precision;  /* accumulation of fp32 convolutions */
  void **bufs;             /* per tensor, in its storage: float (f32, f16) or int8 */
  int num_bufs;            /* tensors when set up (the graph may grow later) */
  int *last_use;           /* node index after which a buffer can go */
  fv_tensor_hook hook;
  void *hook_user;
  size_t f16_saturated;    /* values that saturated at +-65504, since init */
  size_t inputs_sanitized; /* graph input values clamped at FV_INPUT_LIMIT, since init */
  /* Convolutions, the elementwise and int8 boundary layers (requantize, quantize,
   * dequantize, table lookups, flat Add and fp32 binary/unary, the input clamp) and
   * int8 pooling and Resize by 2 run the optimized kernels, bit-exact with the
   * references (fp32 convolutions only in FP32_FAST: docs/numerics.md);
   * weights are packed on a node's first run and kept.  Set reference_kernels before the first run to use the scalar
   * references instead (the tests compare the two). */
  int reference_kernels;
  struct fv_interp_conv *convs; /* per node at init: packed weights, or none */
  int num_convs;
  void *scratch;                /* FV_CONV_ALIGN-aligned, shared by every convolution */
  size_t scratch_bytes;
  /* Node outputs read only inside the run share buffers planned at init by
   * liveness (slots), allocated on first use and kept, so frames after the
   * first allocate nothing and take no page faults; -1: a buffer of its own. */
  int *slot_of;                 /* per tensor */
  struct fv_interp_slot *slots;
  int num_slots;
  void *temps[FV_NODE_MAX_INPUTS + 1]; /* a node's converted inputs (and Concat's rescaled part), kept */
  size_t temp_bytes[FV_NODE_MAX_INPUTS + 1];
} fv_interp;

/* g must have been through fv_graph_prepare (and, for int8 nodes, fv_graph_lower_s8). */
fv_status fv_interp_init(fv_interp *in, const fv_graph *g, fv_precision p, fv_error *err);
/* Float buffer of a graph input (to fill) or output (after a run); for an
 * int8-stored tensor, NULL: use fv_interp_read / fv_interp_write. */
float *fv_interp_buffer(fv_interp *in, int tensor);
/* Copies a tensor out as float (int8 dequantized) / in from float (quantized
 * and sanitised, f16 rounded). */
void fv_interp_read(fv_interp *in, int tensor, float *dst);
void fv_interp_write(fv_interp *in, int tensor, const float *src);
/* Copies each state output into its paired input; zeroes all states. */
void fv_interp_carry_state(fv_interp *in);
void fv_interp_reset_state(fv_interp *in);
/* The sanitising rule of graph inputs (fv_sanitize_f32_ref), in place on every
 * float, non-state graph input; fv_interp_run applies it first.  Returns how
 * many values it clamped. */
size_t fv_interp_sanitize_inputs(fv_interp *in);
fv_status fv_interp_run(fv_interp *in, fv_error *err);
void fv_interp_free(fv_interp *in);

#endif
