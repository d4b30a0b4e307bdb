/* Per-layer error of a precision against the float reference: both run the
 * same prepared graph; hooks keep the float outputs of every node and compare
 * the other run's outputs with them (errors carried through recurrent state
 * are included, as the user sees them). */
#ifndef FV_QUANT_DEBUG_H
#define FV_QUANT_DEBUG_H

#include <stdint.h>

#include "interp.h"

typedef struct fv_layer_error {
  double sum_ref2, sum_err2, max_err;
  uint64_t count, nonfinite;
} fv_layer_error;

typedef struct fv_debugger {
  const fv_graph *g;
  float **ref;               /* per node: float output of the current frame */
  fv_layer_error *err;       /* per node */
} fv_debugger;

fv_status fv_debug_init(fv_debugger *d, const fv_graph *g, fv_error *err);
/* Hooks: install fv_debug_keep on the float interpreter, fv_debug_compare on
 * the other; run the float one first on each frame. */
void fv_debug_keep(void *user, const fv_graph *g, int node, int tensor, const float *data);
void fv_debug_compare(void *user, const fv_graph *g, int node, int tensor, const float *data);
double fv_layer_sqnr_db(const fv_layer_error *e);
void fv_debug_free(fv_debugger *d);

#endif
