/* Explicit precision conversions (quantize, dequantize, round to binary16). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lower_s8.h"

static fv_storage wanted(const fv_graph *g, const fv_node *n, int k) {
  const fv_tensor *t = &g->tensors[n->inputs[k]];
  if (t->data || n->op == FV_OP_CONVERT) return t->storage;
  return n->precision;
}

/* A node `op` from tensor t to a new tensor of t's shape stored as `storage`,
 * both named "<t's name><suffix>"; returns the node, or -1 when out of memory. */
static int add_copy_node(fv_graph *g, fv_op op, int t, const char *suffix, fv_storage storage) {
  char name[600];
  snprintf(name, sizeof name, "%s%s", g->tensors[t].name, suffix);
  const int nt = fv_graph_add_tensor(g, name), nn = fv_graph_add_node(g, op, name);
  if (nt < 0 || nn < 0) return -1;
  fv_tensor *src = &g->tensors[t], *dst = &g->tensors[nt];
  dst->rank = src->rank;
  memcpy(dst->dims, src->dims, sizeof dst->dims);
  dst->storage = storage;
  fv_node *c = &g->nodes[nn];
  c->num_inputs = 1, c->inputs[0] = t;
  c->num_outputs = 1, c->outputs[0] = nt;
  c->precision = storage;
  return nn;
}

/* The schedule is the node array: rebuilds it as the `num` nodes of `order`. */
static fv_status reorder_nodes(fv_graph *g, const int *order, int num, fv_error *err) {
  fv_node *nodes = malloc((size_t)g->cap_nodes * sizeof *nodes);
  if (!nodes) return fv_fail(err, FV_ERR_NOMEM, "%s: out of memory", g->path);
  for (int i = 0; i < num; i++) nodes[i] = g->nodes[order[i]];
  free(g->nodes);
  g->nodes = nodes;
  g->num_nodes = num;
  for (int i = 0; i < g->num_nodes; i++)  /* a dead fused node may still name the tensor */
    for (int k = 0; k < g->nodes[i].num_outputs && !g->nodes[i].dead; k++) g->tensors[g->nodes[i].outputs[k]].producer = i;
  return FV_OK;
}

fv_status fv_graph_insert_conversions(fv_graph *g, fv_error *err) {
  int old_count = g->num_nodes;
  /* at most one conversion per (tensor, precision): 3 slots per tensor */
  int *made = malloc((size_t)g->num_tensors * 3 * sizeof *made);
  int *order = malloc(((size_t)old_count * 2 + 1) * sizeof *order);
  fv_status st = FV_OK;
  if (!made || !order) {
    st = fv_fail(err, FV_ERR_NOMEM, "%s: out of memory", g->path);
    goto done;
  }
  for (int i = 0; i < g->num_tensors * 3; i++) made[i] = -1;
  int num_order = 0;
  for (int n = 0; n < old_count; n++) {
    for (int k = 0; k < g->nodes[n].num_inputs; k++) {
      int t = g->nodes[n].inputs[k];
      if (t < 0 || g->nodes[n].dead) continue;
      fv_storage want = wanted(g, &g->nodes[n], k);
      if (want == g->tensors[t].storage) continue;
      int *slot = &made[t * 3 + want];
      if (*slot < 0) {
        const int nn = add_copy_node(g, FV_OP_CONVERT, t, want == FV_STORE_S8 ? ".s8" : want == FV_STORE_F16 ? ".f16" : ".f32", want);
        if (nn < 0) {
          st = fv_fail(err, FV_ERR_NOMEM, "%s: out of memory", g->path);
          goto done;
        }
        *slot = g->nodes[nn].outputs[0];
        g->tensors[*slot].q = g->tensors[t].q;  /* a quantized copy keeps the scale the consumer was lowered with */
        order[num_order++] = nn;
      }
      g->nodes[n].inputs[k] = *slot;
    }
    order[num_order++] = n;
  }
  st = reorder_nodes(g, order, num_order, err);
done:
  free(made);
  free(order);
  return st;
}

fv_status fv_graph_insert_input_sanitize(fv_graph *g, fv_error *err) {
  int *order = malloc(((size_t)g->num_nodes + (size_t)g->num_inputs + 1) * sizeof *order);
  if (!order) return fv_fail(err, FV_ERR_NOMEM, "%s: out of memory", g->path);
  int num_order = 0;
  for (int i = 0; i < g->num_inputs; i++) {
    const int t = g->inputs[i];
    int state = 0;
    for (int s = 0; s < g->num_states; s++) state |= g->states[s].input == t;
    if (state || g->tensors[t].data || g->tensors[t].storage != FV_STORE_F32 || fv_graph_is_output(g, t)) continue;
    const int nn = add_copy_node(g, FV_OP_SANITIZE, t, ".sanitized", FV_STORE_F32);
    if (nn < 0) {
      free(order);
      return fv_fail(err, FV_ERR_NOMEM, "%s: out of memory", g->path);
    }
    for (int n = 0; n < nn; n++)
      for (int k = 0; k < g->nodes[n].num_inputs; k++)
        if (g->nodes[n].inputs[k] == t) g->nodes[n].inputs[k] = g->nodes[nn].outputs[0];
    order[num_order++] = nn;
  }
  const int added = num_order;
  for (int n = 0; n < g->num_nodes - added; n++) order[num_order++] = n;
  fv_status st = reorder_nodes(g, order, num_order, err);
  free(order);
  return st;
}
