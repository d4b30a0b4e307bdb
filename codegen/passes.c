/* Graph passes after shape inference: pixel (un)shuffle recognition, layout
 * no-ops removed, BatchNorm folded into Conv, activations fused into their
 * producer, dead nodes dropped.  Each keeps every tensor's shape. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "ir.h"
#include "shape.h"

static int single_use(const fv_graph *g, int t, int *consumer) {
  return !fv_graph_is_output(g, t) && fv_graph_consumers(g, t, consumer) == 1;
}

static void replace_uses(fv_graph *g, int from, int to) {
  for (int n = 0; n < g->num_nodes; n++)
    for (int i = 0; i < g->nodes[n].num_inputs; i++)
      if (g->nodes[n].inputs[i] == from) g->nodes[n].inputs[i] = to;
}

static int perm_is(const fv_node *n, const int *p) {
  if (n->attrs.num_perm != 6) return 0;
  for (int i = 0; i < 6; i++)
    if (n->attrs.perm[i] != p[i]) return 0;
  return 1;
}

static void eliminate_dead(fv_graph *g) {
  char *live = calloc((size_t)g->num_tensors + 1, 1);
  if (!live) return;
  for (int i = 0; i < g->num_outputs; i++) live[g->outputs[i]] = 1;
  for (int i = g->num_nodes - 1; i >= 0; i--) {
    fv_node *n = &g->nodes[i];
    if (n->dead) continue;
    int used = 0;
    for (int k = 0; k < n->num_outputs; k++) used |= n->outputs[k] >= 0 && live[n->outputs[k]];
    if (!used) { n->dead = 1; continue; }
    for (int k = 0; k < n->num_inputs; k++)
      if (n->inputs[k] >= 0) live[n->inputs[k]] = 1;
  }
  free(live);
}

static int is_reshape_like(fv_op op) {
  return op == FV_OP_RESHAPE || op == FV_OP_FLATTEN || op == FV_OP_SQUEEZE || op == FV_OP_UNSQUEEZE;
}

/* reshape(reshape(x)) is reshape(x): dense tensors keep their element order. */
static void collapse_reshape_chains(fv_graph *g) {
  for (int i = 0; i < g->num_nodes; i++) {
    fv_node *n = &g->nodes[i];
    if (n->dead || !is_reshape_like(n->op)) continue;
    int p = g->tensors[n->inputs[0]].producer;
    while (p >= 0 && !g->nodes[p].dead && is_reshape_like(g->nodes[p].op)) {
      n->inputs[0] = g->nodes[p].inputs[0];
      p = g->tensors[n->inputs[0]].producer;
    }
  }
}

/* Reshape(4-D -> 6-D) -> Transpose -> Reshape(-> 4-D): the way PyTorch writes
 * pixel_unshuffle (and DepthToSpace/SpaceToDepth in other orders). */
static void recognize_pixel_shuffle(fv_graph *g) {
  collapse_reshape_chains(g);
  eliminate_dead(g);
  static const int s2d_crd[6] = {0, 1, 3, 5, 2, 4}, s2d_dcr[6] = {0, 3, 5, 1, 2, 4};
  static const int d2s_crd[6] = {0, 1, 4, 2, 5, 3}, d2s_dcr[6] = {0, 3, 4, 1, 5, 2};
  for (int i = 0; i < g->num_nodes; i++) {
    fv_node *r1 = &g->nodes[i];
    if (r1->dead || !is_reshape_like(r1->op)) continue;
    const fv_tensor *x = &g->tensors[r1->inputs[0]], *x6 = &g->tensors[r1->outputs[0]];
    int ti, ri;
    if (x->rank != 4 || x6->rank != 6 || x->data || !single_use(g, r1->outputs[0], &ti)) continue;
    fv_node *tr = &g->nodes[ti];
    if (tr->op != FV_OP_TRANSPOSE || !single_use(g, tr->outputs[0], &ri)) continue;
    fv_node *r2 = &g->nodes[ri];
    const fv_tensor *y = &g->tensors[r2->outputs[0]];
    if (!is_reshape_like(r2->op) || y->rank != 4) continue;
    const int64_t *d = x6->dims;
    fv_op op;
    fv_shuffle_order order;
    int block;
    if (perm_is(tr, s2d_crd) && d[3] == d[5]) op = FV_OP_SPACE_TO_DEPTH, order = FV_SHUFFLE_CRD, block = (int)d[3];
    else if (perm_is(tr, s2d_dcr) && d[3] == d[5]) op = FV_OP_SPACE_TO_DEPTH, order = FV_SHUFFLE_DCR, block = (int)d[3];
    else if (perm_is(tr, d2s_crd) && d[2] == d[3]) op = FV_OP_DEPTH_TO_SPACE, order = FV_SHUFFLE_CRD, block = (int)d[2];
    else if (perm_is(tr, d2s_dcr) && d[1] == d[2]) op = FV_OP_DEPTH_TO_SPACE, order = FV_SHUFFLE_DCR, block = (int)d[1];
    else continue;
    int64_t b = block;
    int ok = op == FV_OP_SPACE_TO_DEPTH
                 ? y->dims[1] == x->dims[1] * b * b && y->dims[2] * b == x->dims[2] && y->dims[3] * b == x->dims[3]
                 : y->dims[1] * b * b == x->dims[1] && y->dims[2] == x->dims[2] * b && y->dims[3] == x->dims[3] * b;
    if (!ok) continue;
    r1->op = op;
    r1->attrs.block = block;
    r1->attrs.order = order;
    r1->num_inputs = 1;
    r1->outputs[0] = r2->outputs[0];
    g->tensors[r2->outputs[0]].producer = i;
    tr->dead = r2->dead = 1;
  }
}

static int transpose_is_noop(const fv_graph *g, const fv_node *n) {
  const fv_tensor *x = &g->tensors[n->inputs[0]];
  int last = -1;
  for (int i = 0; i < n->attrs.num_perm; i++) {
    int p = n->attrs.perm[i];
    if (x->dims[p] == 1) continue;
    if (p < last) return 0;
    last = p;
  }
  return 1;
}

static int is_layout_noop(const fv_graph *g, const fv_node *n) {
  switch (n->op) {
  case FV_OP_RESHAPE: case FV_OP_FLATTEN: case FV_OP_SQUEEZE: case FV_OP_UNSQUEEZE:
  case FV_OP_IDENTITY: case FV_OP_DROPOUT: case FV_OP_CAST: return 1;
  case FV_OP_TRANSPOSE: return transpose_is_noop(g, n);
  default: return 0;
  }
}

/* Consumers read the input directly; a graph output keeps an Identity copy. */
static void remove_layout_noops(fv_graph *g) {
  for (int i = 0; i < g->num_nodes; i++) {
    fv_node *n = &g->nodes[i];
    if (n->dead || !is_layout_noop(g, n)) continue;
    if (fv_graph_is_output(g, n->outputs[0])) {
      n->op = FV_OP_IDENTITY;
      n->num_inputs = 1;
      continue;
    }
    replace_uses(g, n->outputs[0], n->inputs[0]);
    n->dead = 1;
  }
}

static void fold_batchnorm(fv_graph *g) {
  for (int i = 0; i < g->num_nodes; i++) {
    fv_node *conv = &g->nodes[i];
    int bi;
    if (conv->dead || conv->op != FV_OP_CONV || conv->act.op != FV_UNARY_IDENTITY ||
        !single_use(g, conv->outputs[0], &bi) || g->nodes[bi].op != FV_OP_BATCHNORM)
      continue;
    fv_node *bn = &g->nodes[bi];
    fv_tensor *w = &g->tensors[conv->inputs[1]];
    const float *scale = g->tensors[bn->inputs[1]].data, *shift = g->tensors[bn->inputs[2]].data;
    const float *mean = g->tensors[bn->inputs[3]].data, *var = g->tensors[bn->inputs[4]].data;
    int64_t oc = w->dims[0], per = fv_tensor_count(w) / oc;
    float *bias = calloc((size_t)oc, sizeof *bias);
    if (!bias) continue;
    if (conv->num_inputs > 2 && conv->inputs[2] >= 0) memcpy(bias, g->tensors[conv->inputs[2]].data, (size_t)oc * sizeof *bias);
    /* fresh tensors: the original weights may be shared with another node */
    char name[512];
    snprintf(name, sizeof name, "%s.w_bn", conv->name);
    int wt = fv_graph_add_tensor(g, name);
    snprintf(name, sizeof name, "%s.b_bn", conv->name);
    int bt = fv_graph_add_tensor(g, name);
    conv = &g->nodes[i], bn = &g->nodes[bi], w = &g->tensors[conv->inputs[1]];
    float *nw = wt >= 0 && bt >= 0 ? malloc((size_t)fv_tensor_count(w) * sizeof *nw) : NULL;
    if (!nw) { free(bias); continue; }
    for (int64_t o = 0; o < oc; o++) {
      double k = scale[o] / sqrt((double)var[o] + bn->attrs.alpha);
      for (int64_t j = 0; j < per; j++) nw[o * per + j] = (float)(((float *)w->data)[o * per + j] * k);
      bias[o] = (float)((bias[o] - mean[o]) * k + shift[o]);
    }
    fv_tensor *tw = &g->tensors[wt], *tb = &g->tensors[bt];
    tw->rank = 4, memcpy(tw->dims, w->dims, sizeof tw->dims), tw->data = nw;
    tb->rank = 1, tb->dims[0] = oc, tb->data = bias;
    conv->inputs[1] = wt, conv->inputs[2] = bt, conv->num_inputs = 3;
    conv->outputs[0] = bn->outputs[0];
    g->tensors[bn->outputs[0]].producer = i;
    bn->dead = 1;
  }
}

/* Only activations that int8 expresses without a table (bounds, a second
 * multiplier) fuse; ELU, tanh and sigmoid stay nodes of their own, which gives
 * the float path the same values. */
static int fusable_activation(fv_op op) {
  return op == FV_OP_RELU || op == FV_OP_LEAKY_RELU || op == FV_OP_CLIP;
}

static void fuse_activations(fv_graph *g) {
  for (int i = 0; i < g->num_nodes; i++) {
    fv_node *conv = &g->nodes[i];
    int ai;
    if (conv->dead || conv->op != FV_OP_CONV || conv->act.op != FV_UNARY_IDENTITY ||
        !single_use(g, conv->outputs[0], &ai) || !fusable_activation(g->nodes[ai].op) ||
        g->nodes[ai].num_inputs != 1)
      continue;
    fv_node *act = &g->nodes[ai];
    conv->act = fv_node_activation(act);
    conv->act_op = act->op;
    conv->act_name = strdup(act->name);
    conv->outputs[0] = act->outputs[0];
    g->tensors[act->outputs[0]].producer = i;
    act->dead = 1;
  }
}

fv_status fv_graph_prepare(fv_graph *g, const fv_bind *bind, fv_error *err) {
  fv_status st = fv_graph_infer(g, bind, err);
  if (st) return st;
  recognize_pixel_shuffle(g);
  remove_layout_noops(g);
  fold_batchnorm(g);
  fuse_activations(g);
  eliminate_dead(g);
  for (int i = 0; i < g->num_nodes; i++) {
    const fv_node *n = &g->nodes[i];
    if (n->dead) continue;
    if (n->op == FV_OP_TRANSPOSE)
      return fv_fail(err, FV_ERR_UNSUPPORTED,
                     "%s: node \"%s\" (Transpose): only layout no-ops and pixel (un)shuffle patterns are supported",
                     g->path, n->name);
    if (n->op == FV_OP_SHAPE || n->op == FV_OP_GATHER || n->op == FV_OP_CONSTANT_OF_SHAPE)
      return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: node \"%s\" (%s): does not fold to a constant",
                     g->path, n->name, fv_op_name(n->op));
  }
  for (int i = 0; i < g->num_outputs; i++)
    if (g->tensors[g->outputs[i]].dtype != FV_DTYPE_FLOAT32)
      return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: output \"%s\" is not float", g->path,
                     g->tensors[g->outputs[i]].name);
  return FV_OK;
}
