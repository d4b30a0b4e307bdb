/* Content-adaptive bands (fovea compile --skip-unblurred, docs/foveation.md
 * "DeepFocus tile skipping"): which chains can skip a band, and which of
 * their layers a skipped band still runs.
 *
 * The pattern is the gated tail of DeepFocus as int8 lowering leaves it:
 *   out = Relu(Add(x, Mul(y, gate)))
 * with gate from a Clip whose lower bound is 0 and y a float Convert of an
 * int8 tensor, all float32, out a whole output of the chain.  y is finite
 * (a dequantized int8 value), so where gate is +-0 the product is +-0 and
 * x + (+-0) is x except for x = -0, where only the sign of the zero differs;
 * Relu maps both zeros to +0 (x > 0 ? x : 0).  So out = Relu(x + 0) with y
 * set to 0, bit for bit, and a band whose gate rows are all zero runs only
 * the layers the outputs need besides y: the gate path and the tail. */
#include <stdlib.h>
#include <string.h>

#include "emit.h"
#include "emit_internal.h"

static int chain_pos(const fv_tile_chain *ch, int ni) {
  for (int i = 0; i < ch->num_nodes; i++)
    if (ch->nodes[i] == ni) return i;
  return -1;
}

/* The node of the chain that produces t, or -1 (outside it, or an input). */
static int chain_producer(const fv_graph *g, const fv_tile_chain *ch, int t) {
  if (t < 0 || g->tensors[t].producer < 0) return -1;
  return chain_pos(ch, g->tensors[t].producer) >= 0 ? g->tensors[t].producer : -1;
}

/* Whether t is read by node `only` and by no other live node. */
static int sole_consumer(const fv_graph *g, int t, int only) {
  for (int i = 0; i < g->num_nodes; i++) {
    const fv_node *n = &g->nodes[i];
    if (n->dead || i == only) continue;
    for (int k = 0; k < n->num_inputs; k++)
      if (n->inputs[k] == t) return 0;
  }
  for (int i = 0; i < g->num_outputs; i++)
    if (g->outputs[i] == t) return 0;
  return 1;
}

static int plain_f32(const fv_graph *g, int ni, fv_op op) {
  const fv_node *n = &g->nodes[ni];
  return n->op == op && n->act.op == FV_UNARY_IDENTITY && n->precision == FV_STORE_F32 &&
         g->tensors[n->outputs[0]].storage == FV_STORE_F32;
}

static int same_dims(const fv_graph *g, int a, int b) {
  int64_t da[4], db[4];
  fv_emit_dims4(g, a, da);
  fv_emit_dims4(g, b, db);
  return !memcmp(da, db, sizeof da);
}

/* Mul m of the chain, with out = Relu(Add(x, m)): its gate and y operands. */
static int gated_mul(const fv_graph *g, const fv_tile_chain *ch, int m, fv_skip *s) {
  const fv_node *n = &g->nodes[m];
  for (int gi = 0; gi < 2; gi++) {
    const int gate = n->inputs[gi], y = n->inputs[1 - gi];
    const int gp = chain_producer(g, ch, gate), yp = chain_producer(g, ch, y);
    if (gate < 0 || y < 0 || gp < 0 || yp < 0) continue;
    const fv_node *clip = &g->nodes[gp], *conv = &g->nodes[yp];
    if (!plain_f32(g, gp, FV_OP_CLIP) || clip->attrs.alpha != 0.0f) continue;
    if (conv->op != FV_OP_CONVERT || g->tensors[conv->inputs[0]].storage != FV_STORE_S8 ||
        g->tensors[y].storage != FV_STORE_F32)
      continue;
    const int ky = fv_tile_find(ch, y);
    if (ky < 0 || ch->tensors[ky].kind != FV_TILE_BAND || !same_dims(g, y, n->outputs[0])) continue;
    s->mul = m, s->gate_input = gi, s->y_input = 1 - gi, s->gate_node = gp;
    return 1;
  }
  return 0;
}

/* keep[i]: chain node i is needed by a whole output of the chain without
 * going through the Mul's y operand (a backward walk from their producers). */
static int mark_keep(const fv_graph *g, const fv_tile_chain *ch, fv_skip *s) {
  int *stack = malloc((size_t)ch->num_nodes * sizeof *stack), top = 0;
  s->keep = calloc((size_t)ch->num_nodes, 1);
  if (!stack || !s->keep) {
    free(stack);
    return 0;
  }
  for (int k = 0; k < ch->num_tensors; k++) {
    const fv_tile_tensor *tt = &ch->tensors[k];
    const int p = tt->kind == FV_TILE_FULL_OUT || tt->kind == FV_TILE_BOTH ? chain_producer(g, ch, tt->tensor) : -1;
    const int i = p >= 0 ? chain_pos(ch, p) : -1;
    if (i >= 0 && !s->keep[i]) s->keep[i] = 1, stack[top++] = i;
  }
  while (top > 0) {
    const int ni = ch->nodes[stack[--top]];
    const fv_node *n = &g->nodes[ni];
    for (int k = 0; k < n->num_inputs; k++) {
      if (ni == s->mul && k == s->y_input) continue;
      const int p = chain_producer(g, ch, n->inputs[k]);
      const int i = p >= 0 ? chain_pos(ch, p) : -1;
      if (i >= 0 && !s->keep[i]) s->keep[i] = 1, stack[top++] = i;
    }
  }
  free(stack);
  return 1;
}

static int has_state(const fv_graph *g, const fv_tile_chain *ch) {
  for (int i = 0; i < g->num_states; i++)
    if (fv_tile_find(ch, g->states[i].output) >= 0 || fv_tile_find(ch, g->states[i].input) >= 0) return 1;
  return 0;
}

int fv_skip_find(const fv_graph *g, const fv_tile_chain *ch, fv_skip *s) {
  memset(s, 0, sizeof *s);
  if (has_state(g, ch)) return 0;
  for (int i = 0; i < ch->num_nodes; i++) {
    const int r = ch->nodes[i];
    const int k = fv_tile_find(ch, g->nodes[r].outputs[0]);
    if (!plain_f32(g, r, FV_OP_RELU) || k < 0 || ch->tensors[k].kind != FV_TILE_FULL_OUT) continue;
    const int a = chain_producer(g, ch, g->nodes[r].inputs[0]);
    if (a < 0 || !plain_f32(g, a, FV_OP_ADD) || !sole_consumer(g, g->nodes[a].outputs[0], r)) continue;
    for (int ai = 0; ai < 2; ai++) {
      const int m = chain_producer(g, ch, g->nodes[a].inputs[ai]);
      if (m < 0 || !plain_f32(g, m, FV_OP_MUL) || !sole_consumer(g, g->nodes[m].outputs[0], a)) continue;
      if (!gated_mul(g, ch, m, s)) continue;
      if (!mark_keep(g, ch, s)) return 0;
      const int yp = chain_pos(ch, g->tensors[g->nodes[m].inputs[s->y_input]].producer);
      int skipped = 0;
      for (int j = 0; j < ch->num_nodes; j++) skipped += !s->keep[j];
      if (!s->keep[yp] && skipped > 0) {
        s->check_after = chain_pos(ch, s->gate_node);
        return 1;
      }
      fv_skip_free(s);
    }
  }
  return 0;
}

void fv_skip_free(fv_skip *s) {
  free(s->keep);
  s->keep = NULL;
}

int fv_skip_count_chains(const fv_graph *g, const fv_tile_plan *tp) {
  int count = 0;
  for (int c = 0; tp && c < tp->num_chains; c++) {
    fv_skip s;
    if (fv_skip_find(g, &tp->chains[c], &s)) count++;
    fv_skip_free(&s);
  }
  return count;
}
