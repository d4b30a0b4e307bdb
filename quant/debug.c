#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "debug.h"

fv_status fv_debug_init(fv_debugger *d, const fv_graph *g, fv_error *err) {
  memset(d, 0, sizeof *d);
  d->g = g;
  d->ref = calloc((size_t)g->num_nodes + 1, sizeof *d->ref);
  d->err = calloc((size_t)g->num_nodes + 1, sizeof *d->err);
  if (!d->ref || !d->err) {
    fv_debug_free(d);
    return fv_fail(err, FV_ERR_NOMEM, "%s: out of memory", g->path);
  }
  return FV_OK;
}

void fv_debug_keep(void *user, const fv_graph *g, int node, int tensor, const float *data) {
  fv_debugger *d = user;
  size_t n = (size_t)fv_tensor_count(&g->tensors[tensor]);
  if (!d->ref[node]) d->ref[node] = malloc(n * sizeof(float) + 1);
  if (d->ref[node]) memcpy(d->ref[node], data, n * sizeof(float));
}

void fv_debug_compare(void *user, const fv_graph *g, int node, int tensor, const float *data) {
  fv_debugger *d = user;
  if (!d->ref[node]) return;
  size_t n = (size_t)fv_tensor_count(&g->tensors[tensor]);
  fv_layer_error *e = &d->err[node];
  for (size_t i = 0; i < n; i++) {
    double r = d->ref[node][i], x = data[i], diff = x - r;
    if (!isfinite(x) || !isfinite(r)) {
      e->nonfinite++;
      continue;
    }
    e->sum_ref2 += r * r;
    e->sum_err2 += diff * diff;
    if (fabs(diff) > e->max_err) e->max_err = fabs(diff);
    e->count++;
  }
}

double fv_layer_sqnr_db(const fv_layer_error *e) {
  if (e->sum_err2 <= 0) return INFINITY;
  return 10.0 * log10(e->sum_ref2 / e->sum_err2);
}

void fv_debug_free(fv_debugger *d) {
  if (d->ref)
    for (int n = 0; n < d->g->num_nodes; n++) free(d->ref[n]);
  free(d->ref);
  free(d->err);
  memset(d, 0, sizeof *d);
}
