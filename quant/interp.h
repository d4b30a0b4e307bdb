/* Reference interpreters of the IR over the runtime's reference kernels.
 * fp32 is the ground truth every other path is checked against. */
#ifndef FV_QUANT_INTERP_H
#define FV_QUANT_INTERP_H

#include "../codegen/ir.h"

typedef enum fv_precision { FV_PRECISION_FP32, FV_PRECISION_FP32_ACC64 } fv_precision;

/* Called after each node with every tensor it produced. */
typedef void (*fv_tensor_hook)(void *user, const fv_graph *g, int node, int tensor, const float *data);

typedef struct fv_interp {
  const fv_graph *g;
  fv_precision precision;
  float **bufs;          /* per tensor; NULL for constants and dead tensors */
  int *last_use;         /* node index after which a buffer can go */
  fv_tensor_hook hook;
  void *hook_user;
} fv_interp;

/* g must have been through fv_graph_prepare. */
fv_status fv_interp_init(fv_interp *in, const fv_graph *g, fv_precision p, fv_error *err);
/* Buffer of a graph input (to fill) or, after a run, of a graph output. */
float *fv_interp_buffer(fv_interp *in, int tensor);
fv_status fv_interp_run(fv_interp *in, fv_error *err);
void fv_interp_free(fv_interp *in);

#endif
