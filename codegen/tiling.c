/* Tile planning (see tiling.h and docs/memory-planning.md). */
#include <limits.h>
#include <stdlib.h>
#include <string.h>

#include "tiling.h"

#define DEFAULT_BUDGET (256 * 1024)

static int storage(const fv_graph *g, int t) { return t < 0 ? -1 : fv_graph_storage(g, t); }

static int is_const(const fv_graph *g, int t) { return g->tensors[t].data != NULL; }

/* Extent of tensor t along a spatial axis: 0 rows (dim 2), 1 columns (dim 3). */
static int extent_of(const fv_graph *g, int t, int axis) {
  int64_t d[4];
  fv_tensor_dims4(&g->tensors[t], d);
  return (int)d[2 + axis];
}

static int height_of(const fv_graph *g, int t) { return extent_of(g, t, 0); }

static int64_t row_bytes_of(const fv_graph *g, const int *elem_size, int t) {
  int64_t d[4];
  fv_tensor_dims4(&g->tensors[t], d);
  return d[0] * d[1] * d[3] * elem_size[t];
}

/* Whether n computes its output rows (axis 0; columns: axis 1) from a bounded
 * window of input rows, at the same resolution, through a row permutation
 * (SpaceToDepth and DepthToSpace), or across the U-Net's level changes: 2x2/2
 * pooling and nearest upsampling.  Other strided layers and downsampling
 * Resize are left out: fusing across a resolution change multiplies the halo
 * by its factor. */
int fv_tile_axis_local(const fv_graph *g, const fv_node *n, int axis) {
  if (n->num_outputs < 1 || n->outputs[0] < 0) return 0;
  for (int k = 1; k < n->num_outputs; k++)
    if (n->outputs[k] >= 0) return 0;
  const fv_tensor *y = &g->tensors[n->outputs[0]];
  if (y->data || y->rank != 4 || y->dims[2 + axis] <= 1) return 0;
  int hy = (int)y->dims[2 + axis];
  const fv_op_halo halo = fv_op_traits_of(n->op)->halo;
  switch (halo) {
  case FV_HALO_WINDOW:
    if (n->attrs.stride[axis] != 1) return 0;
    for (int k = 1; k < n->num_inputs; k++)
      if (n->inputs[k] >= 0 && !is_const(g, n->inputs[k])) return 0;
    return g->tensors[n->inputs[0]].rank == 4;
  case FV_HALO_POOL: {
    /* 2x2/2 unpadded: output row y reads input rows 2y and 2y + 1 (the halo doubles going down) */
    const int *k = n->attrs.kernel, *s = n->attrs.stride, *p = n->attrs.pads;
    const int down2 = k[0] == 2 && k[1] == 2 && s[0] == 2 && s[1] == 2 && !p[0] && !p[1] && !p[2] && !p[3];
    return (s[axis] == 1 || down2) && g->tensors[n->inputs[0]].rank == 4;
  }
  case FV_HALO_S2D: case FV_HALO_D2S:
    return g->tensors[n->inputs[0]].rank == 4 && n->attrs.block >= 1;
  case FV_HALO_RESIZE:
    /* nearest upsampling: each output row copies one input row, and the halo
     * shrinks going up (the U-Net decoder); downsampling would grow it */
    for (int k = 1; k < n->num_inputs; k++)
      if (n->inputs[k] >= 0 && !is_const(g, n->inputs[k])) return 0;
    return n->attrs.resize_mode == FV_RESIZE_NEAREST && g->tensors[n->inputs[0]].rank == 4 &&
           extent_of(g, n->inputs[0], axis) <= hy;
  case FV_HALO_CONCAT:
    if (n->attrs.axis == 2 + axis) return 0;
    break;
  case FV_HALO_APPLY:  /* edge padding reads clamped rows, which a band holding its halo has */
    if (g->tensors[n->inputs[0]].rank != 4) return 0;
    break;
  case FV_HALO_SAME: break;
  case FV_HALO_NONE: return 0;
  }
  for (int k = 0; k < n->num_inputs; k++) {
    int x = n->inputs[k];
    if (x < 0 || is_const(g, x)) continue;
    int hx = extent_of(g, x, axis);
    if (hx != hy && !(hx == 1 && halo != FV_HALO_CONCAT)) return 0;
  }
  return 1;
}

static int row_local(const fv_graph *g, const fv_node *n) { return fv_tile_axis_local(g, n, 0); }

/* Halvings from height hi down to lo (hi >= lo >= 1): 720 -> 360 is one, 45 -> 22 one. */
static int halvings(int hi, int lo) {
  int k = 0;
  while ((hi >> k) > lo) k++;
  return k;
}

/* The heights of n's output and non-constant inputs: [*lo, *hi]. */
static void height_range(const fv_graph *g, const fv_node *n, int *lo, int *hi) {
  *lo = *hi = height_of(g, n->outputs[0]);
  for (int k = 0; k < n->num_inputs; k++) {
    if (n->inputs[k] < 0 || is_const(g, n->inputs[k])) continue;
    const int h = height_of(g, n->inputs[k]);
    if (h <= 1) continue;  /* a broadcast operand */
    if (h < *lo) *lo = h;
    if (h > *hi) *hi = h;
  }
}

/* Input rows [*lo, *hi) (axis 0; columns: axis 1) that output rows [a, b) of
 * n read from input k; empty (0, 0) when none (all padding, or an empty request). */
void fv_tile_axis_map(const fv_graph *g, const fv_node *n, int k, int axis, int a, int b, int *lo, int *hi) {
  int hx = extent_of(g, n->inputs[k], axis);
  int64_t l, h;
  if (a >= b) { *lo = *hi = 0; return; }
  const fv_op_halo halo = fv_op_traits_of(n->op)->halo;
  switch (halo) {
  case FV_HALO_WINDOW: case FV_HALO_POOL: {
    int s = n->attrs.stride[axis], kh = n->attrs.kernel[axis], pt = n->attrs.pads[axis];
    int d = halo == FV_HALO_WINDOW ? n->attrs.dilation[axis] : 1;
    l = (int64_t)a * s - pt;
    h = (int64_t)(b - 1) * s - pt + (int64_t)d * (kh - 1) + 1;
    break;
  }
  case FV_HALO_APPLY:  /* x through the centred window, the weights row for row */
    l = k ? a : a - n->attrs.pads[axis];
    h = k ? b : b + n->attrs.pads[axis];
    break;
  case FV_HALO_S2D:
    l = (int64_t)a * n->attrs.block, h = (int64_t)b * n->attrs.block;
    break;
  case FV_HALO_D2S:
    l = a / n->attrs.block, h = (b - 1) / n->attrs.block + 1;
    break;
  case FV_HALO_RESIZE: {
    /* the source row is monotone in the output row */
    const int hy = extent_of(g, n->outputs[0], axis);
    const float scale = axis ? n->attrs.scale_w : n->attrs.scale_h;
    fv_resize_params rp = {n->attrs.resize_mode, n->attrs.coord, n->attrs.nearest, 1, hx, 1, hy, 1, scale, scale};
    l = fv_resize_nearest_source(&rp, a, hx, hy, scale);
    h = fv_resize_nearest_source(&rp, b - 1, hx, hy, scale) + 1;
    break;
  }
  default:
    if (hx == 1) l = 0, h = 1;
    else l = a, h = b;
  }
  if (l < 0) l = 0;
  if (h > hx) h = hx;
  if (l >= h) l = h = 0;
  *lo = (int)l, *hi = (int)h;
}

void fv_tile_share(int height, int num_bands, int b, int *row0, int *row1) {
  *row0 = (int)((int64_t)b * height / num_bands);
  *row1 = (int)((int64_t)(b + 1) * height / num_bands);
}

int fv_tile_find(const fv_tile_chain *c, int t) {
  for (int k = 0; k < c->num_tensors; k++)
    if (c->tensors[k].tensor == t) return k;
  return -1;
}

/* Consumers of every tensor (live nodes only), as CSR, and its producer.
 * Producers come from the live nodes' outputs, not fv_tensor.producer: a dead
 * fused activation node still names the output it gave its Conv. */
typedef struct uses {
  int *start, *list;
  int *prod;
} uses;

static int uses_build(const fv_graph *g, uses *u) {
  u->start = calloc((size_t)g->num_tensors + 1, sizeof *u->start);
  int total = 0;
  for (int i = 0; i < g->num_nodes; i++)
    if (!g->nodes[i].dead) total += g->nodes[i].num_inputs;
  u->list = malloc(((size_t)total + 1) * sizeof *u->list);
  int *fill = calloc((size_t)g->num_tensors + 1, sizeof *fill);
  u->prod = malloc(((size_t)g->num_tensors + 1) * sizeof *u->prod);
  if (!u->start || !u->list || !fill || !u->prod) {
    free(fill);
    return -1;
  }
  for (int t = 0; t < g->num_tensors; t++) u->prod[t] = -1;
  for (int i = 0; i < g->num_nodes; i++)
    for (int o = 0; !g->nodes[i].dead && o < g->nodes[i].num_outputs; o++) {
      int t = storage(g, g->nodes[i].outputs[o]);
      if (t >= 0 && u->prod[t] < 0) u->prod[t] = i;
    }
  for (int i = 0; i < g->num_nodes; i++) {
    const fv_node *n = &g->nodes[i];
    if (n->dead) continue;
    for (int k = 0; k < n->num_inputs; k++) {
      int x = storage(g, n->inputs[k]);
      /* a node reading a tensor twice is one use */
      int dup = 0;
      for (int j = 0; j < k; j++) dup |= storage(g, n->inputs[j]) == x;
      if (x >= 0 && !dup) u->start[x + 1]++;
    }
  }
  for (int t = 0; t < g->num_tensors; t++) u->start[t + 1] += u->start[t];
  for (int i = 0; i < g->num_nodes; i++) {
    const fv_node *n = &g->nodes[i];
    if (n->dead) continue;
    for (int k = 0; k < n->num_inputs; k++) {
      int x = storage(g, n->inputs[k]);
      int dup = 0;
      for (int j = 0; j < k; j++) dup |= storage(g, n->inputs[j]) == x;
      if (x >= 0 && !dup) u->list[u->start[x] + fill[x]++] = i;
    }
  }
  free(fill);
  return 0;
}

static void uses_free(uses *u) {
  free(u->start);
  free(u->list);
  free(u->prod);
}

static int producer_of(const uses *u, int t) { return t >= 0 ? u->prod[t] : -1; }

/* Whether the node set `in` is convex: no path leaves it and comes back.
 * Only convex sets can run as one unit. */
static int convex(const fv_graph *g, const uses *u, const char *in, int *stack, char *seen) {
  int top = 0;
  memset(seen, 0, (size_t)g->num_nodes);
  for (int v = 0; v < g->num_nodes; v++) {
    if (!in[v]) continue;
    const fv_node *n = &g->nodes[v];
    for (int o = 0; o < n->num_outputs; o++) {
      int t = storage(g, n->outputs[o]);
      if (t < 0) continue;
      for (int j = u->start[t]; j < u->start[t + 1]; j++) {
        int c = u->list[j];
        if (!in[c] && !seen[c]) seen[c] = 1, stack[top++] = c;
      }
    }
  }
  while (top > 0) {
    const fv_node *n = &g->nodes[stack[--top]];
    for (int o = 0; o < n->num_outputs; o++) {
      int t = storage(g, n->outputs[o]);
      if (t < 0) continue;
      for (int j = u->start[t]; j < u->start[t + 1]; j++) {
        int c = u->list[j];
        if (in[c]) return 0;
        if (!seen[c]) seen[c] = 1, stack[top++] = c;
      }
    }
  }
  return 1;
}

/* Per chain node: where its output and inputs sit in the chain's tensors. */
typedef struct node_slots {
  int node, step, out;
  int in[FV_NODE_MAX_INPUTS]; /* -1: constant or absent */
} node_slots;

typedef struct chain_work {
  node_slots *ns;
  int *r0, *r1;  /* scratch: [band * T + k] */
} chain_work;

/* Computes every band's row intervals for n_bands bands, the band buffer
 * rows, working set and recompute; fills c (tables into w). */
static void evaluate(const fv_graph *g, const int *elem_size, fv_tile_chain *c, chain_work *w, int n_bands) {
  int T = c->num_tensors;
  for (int b = 0; b < n_bands; b++) {
    int *r0 = w->r0 + (size_t)b * T, *r1 = w->r1 + (size_t)b * T;
    for (int k = 0; k < T; k++) {
      r0[k] = r1[k] = 0;
      if (c->tensors[k].kind == FV_TILE_FULL_OUT || c->tensors[k].kind == FV_TILE_BOTH)
        fv_tile_share(c->tensors[k].height, n_bands, b, &r0[k], &r1[k]);
    }
    /* consumers before producers: each node computes the hull of what its
     * consumers in this band read */
    for (int j = c->num_nodes - 1; j >= 0; j--) {
      const node_slots *s = &w->ns[j];
      const fv_node *n = &g->nodes[s->node];
      if (r0[s->out] >= r1[s->out]) continue;
      for (int k = 0; k < n->num_inputs; k++) {
        int x = s->in[k];
        if (x < 0) continue;
        int lo, hi;
        fv_tile_axis_map(g, n, k, 0, r0[s->out], r1[s->out], &lo, &hi);
        if (lo >= hi) continue;
        if (r0[x] >= r1[x]) r0[x] = lo, r1[x] = hi;
        else {
          if (lo < r0[x]) r0[x] = lo;
          if (hi > r1[x]) r1[x] = hi;
        }
      }
    }
  }
  c->num_bands = n_bands;
  c->band_bytes = 0;
  c->halo = 0;
  int ref_share = (c->ref_height + n_bands - 1) / n_bands;
  c->band_rows = ref_share;
  for (int k = 0; k < T; k++) {
    int most = 0;
    for (int b = 0; b < n_bands; b++) {
      int len = w->r1[(size_t)b * T + k] - w->r0[(size_t)b * T + k];
      if (len > most) most = len;
    }
    fv_tile_tensor *tt = &c->tensors[k];
    tt->rows = most;
    int share = (tt->height + n_bands - 1) / n_bands;
    if (most - share > c->halo) c->halo = most - share;
    if (tt->kind == FV_TILE_BAND || tt->kind == FV_TILE_BOTH) c->band_bytes += (int64_t)most * tt->row_bytes;
  }
  /* working set: what one band touches at its busiest step */
  c->working_set = 0;
  for (int b = 0; b < n_bands; b++) {
    const int *r0 = w->r0 + (size_t)b * T, *r1 = w->r1 + (size_t)b * T;
    for (int j = 0; j < c->num_nodes; j++) {
      const node_slots *s = &w->ns[j];
      const fv_node *n = &g->nodes[s->node];
      int64_t ws = n->params * elem_size[c->tensors[s->out].tensor];
      for (int k = 0; k < T; k++) {
        const fv_tile_tensor *tt = &c->tensors[k];
        if ((tt->kind == FV_TILE_BAND || tt->kind == FV_TILE_BOTH) && tt->first_step <= s->step &&
            s->step <= tt->last_step)
          ws += (int64_t)tt->rows * tt->row_bytes;
      }
      /* rows of whole tensors this step reads or writes */
      const fv_tile_tensor *yt = &c->tensors[s->out];
      if (yt->kind == FV_TILE_FULL_OUT) ws += (int64_t)(r1[s->out] - r0[s->out]) * yt->row_bytes;
      if (yt->kind == FV_TILE_BOTH) {
        int a, e;
        fv_tile_share(yt->height, n_bands, b, &a, &e);
        ws += (int64_t)(e - a) * yt->row_bytes;
      }
      for (int k = 0; k < n->num_inputs; k++) {
        int x = s->in[k];
        int dup = 0;
        for (int q = 0; q < k; q++) dup |= s->in[q] == x;
        if (x >= 0 && !dup && c->tensors[x].kind == FV_TILE_FULL_IN)
          ws += (int64_t)(r1[x] - r0[x]) * c->tensors[x].row_bytes;
      }
      if (ws > c->working_set) c->working_set = ws;
    }
  }
  /* recompute: rows computed over all bands beyond the tensor's height */
  c->extra_macs = 0;
  for (int j = 0; j < c->num_nodes; j++) {
    const node_slots *s = &w->ns[j];
    const fv_node *n = &g->nodes[s->node];
    if (n->macs <= 0) continue;
    int64_t total = 0;
    for (int b = 0; b < n_bands; b++) total += w->r1[(size_t)b * T + s->out] - w->r0[(size_t)b * T + s->out];
    int h = c->tensors[s->out].height;
    if (total > h) c->extra_macs += (total - h) * n->macs / h;
  }
}

static int within_cap(const fv_tile_chain *c, double cap) {
  return (double)c->extra_macs <= cap * (double)c->macs;
}

/* Chooses the band count for c and stores its tables. */
static fv_status plan_chain(const fv_graph *g, const fv_tile_opts *o, const fv_tile_plan *tp, fv_tile_chain *c,
                            chain_work *w, fv_error *err) {
  int H = c->ref_height, n_bands;
  if (o->band_rows > 0) {
    n_bands = (H + o->band_rows - 1) / o->band_rows;
  } else {
    /* most bands within the recompute cap (recompute grows as bands thin) */
    int lo = 1, hi = H;
    while (lo < hi) {
      int mid = lo + (hi - lo + 1) / 2;
      evaluate(g, o->elem_size, c, w, mid);
      if (within_cap(c, tp->max_recompute)) lo = mid;
      else hi = mid - 1;
    }
    int cap = lo;
    /* fewest bands that fit half the L2, else half the L3 (the working set
     * shrinks as bands get thinner), if the cap allows that many */
    n_bands = cap;
    const int64_t budgets[2] = {tp->budget, tp->budget_l3};
    for (int level = 0; level < 2; level++) {
      if (budgets[level] <= 0) continue;
      evaluate(g, o->elem_size, c, w, cap);
      if (c->working_set > budgets[level]) continue;
      lo = 1, hi = cap;
      while (lo < hi) {
        int mid = lo + (hi - lo) / 2;
        evaluate(g, o->elem_size, c, w, mid);
        if (c->working_set <= budgets[level]) hi = mid;
        else lo = mid + 1;
      }
      n_bands = lo;
      break;
    }
  }
  if (n_bands < 1) n_bands = 1;
  if (n_bands > H) n_bands = H;
  evaluate(g, o->elem_size, c, w, n_bands);
  c->fits = c->working_set <= tp->budget ? 1 : tp->budget_l3 > 0 && c->working_set <= tp->budget_l3 ? 2 : 0;
  size_t cells = (size_t)n_bands * (size_t)c->num_tensors;
  c->row0 = malloc((cells + 1) * sizeof *c->row0);
  c->row1 = malloc((cells + 1) * sizeof *c->row1);
  if (!c->row0 || !c->row1) return fv_fail(err, FV_ERR_NOMEM, "%s: tile plan: out of memory", g->path);
  memcpy(c->row0, w->r0, cells * sizeof *c->row0);
  memcpy(c->row1, w->r1, cells * sizeof *c->row1);
  return FV_OK;
}

/* The chain's tensors and their kinds; 0 when nothing in it is an
 * intermediate (then fusing saves nothing and the chain is dropped). */
static int describe_chain(const fv_graph *g, const int *elem_size, const uses *u, const int *label, int id,
                          fv_tile_chain *c, node_slots *ns, const int *node_step) {
  int T = 0, intermediates = 0;
  for (int j = 0; j < c->num_nodes; j++) {
    const fv_node *n = &g->nodes[c->nodes[j]];
    ns[j].node = c->nodes[j];
    ns[j].step = node_step[c->nodes[j]];
    for (int k = -1; k < n->num_inputs; k++) {
      int t = storage(g, k < 0 ? n->outputs[0] : n->inputs[k]);
      int slot = -1;
      if (t >= 0 && !is_const(g, t)) {
        for (int q = 0; q < T && slot < 0; q++)
          if (c->tensors[q].tensor == t) slot = q;
        if (slot < 0) {
          slot = T++;
          fv_tile_tensor *tt = &c->tensors[slot];
          memset(tt, 0, sizeof *tt);
          tt->tensor = t;
          tt->height = height_of(g, t);
          tt->row_bytes = row_bytes_of(g, elem_size, t);
          tt->first_step = tt->last_step = -1;
          int p = producer_of(u, t);
          if (p >= 0 && label[p] == id) {
            int inside = 0, outside = fv_graph_is_output(g, t);
            for (int q = u->start[t]; q < u->start[t + 1]; q++) {
              if (label[u->list[q]] == id) {
                inside = 1;
                if (node_step[u->list[q]] > tt->last_step) tt->last_step = node_step[u->list[q]];
              } else {
                outside = 1;
              }
            }
            tt->first_step = node_step[p];
            tt->kind = inside && outside ? FV_TILE_BOTH : inside ? FV_TILE_BAND : FV_TILE_FULL_OUT;
            intermediates += inside;
          } else {
            tt->kind = FV_TILE_FULL_IN;
          }
        }
      }
      if (k < 0) ns[j].out = slot;
      else ns[j].in[k] = slot;
    }
  }
  c->num_tensors = T;
  return intermediates > 0;
}

void fv_tile_plan_free(fv_tile_plan *tp) {
  for (int i = 0; i < tp->num_chains; i++) {
    free(tp->chains[i].nodes);
    free(tp->chains[i].tensors);
    free(tp->chains[i].row0);
    free(tp->chains[i].row1);
  }
  free(tp->chains);
  free(tp->steps);
  free(tp->node_step);
  free(tp->node_chain);
  memset(tp, 0, sizeof *tp);
}

/* Distinct inputs of n that other units produce: the dependencies schedule() counts. */
static int is_first_use(const fv_graph *g, const fv_node *n, int k) {
  int x = storage(g, n->inputs[k]);
  for (int j = 0; j < k; j++)
    if (storage(g, n->inputs[j]) == x) return 0;
  return x >= 0;
}

fv_status fv_tile_plan_copy(fv_tile_plan *dst, const fv_tile_plan *src, int num_nodes, fv_error *err) {
  *dst = *src;
  dst->steps = malloc(((size_t)src->num_steps + 1) * sizeof *dst->steps);
  dst->node_step = malloc(((size_t)num_nodes + 1) * sizeof *dst->node_step);
  dst->node_chain = malloc(((size_t)num_nodes + 1) * sizeof *dst->node_chain);
  dst->chains = calloc((size_t)src->num_chains + 1, sizeof *dst->chains);
  int ok = dst->steps && dst->node_step && dst->node_chain && dst->chains;
  if (ok) {
    memcpy(dst->steps, src->steps, (size_t)src->num_steps * sizeof *dst->steps);
    memcpy(dst->node_step, src->node_step, (size_t)num_nodes * sizeof *dst->node_step);
    memcpy(dst->node_chain, src->node_chain, (size_t)num_nodes * sizeof *dst->node_chain);
  }
  dst->num_chains = 0;
  for (int i = 0; ok && i < src->num_chains; i++) {
    const fv_tile_chain *s = &src->chains[i];
    fv_tile_chain *d = &dst->chains[i];
    size_t cells = (size_t)s->num_bands * (size_t)s->num_tensors + 1;
    *d = *s;
    d->nodes = malloc((size_t)s->num_nodes * sizeof *d->nodes);
    d->tensors = malloc(((size_t)s->num_tensors + 1) * sizeof *d->tensors);
    d->row0 = malloc(cells * sizeof *d->row0);
    d->row1 = malloc(cells * sizeof *d->row1);
    dst->num_chains++;
    if (!(ok = d->nodes && d->tensors && d->row0 && d->row1)) break;
    memcpy(d->nodes, s->nodes, (size_t)s->num_nodes * sizeof *d->nodes);
    memcpy(d->tensors, s->tensors, (size_t)s->num_tensors * sizeof *d->tensors);
    memcpy(d->row0, s->row0, cells * sizeof *d->row0);
    memcpy(d->row1, s->row1, cells * sizeof *d->row1);
  }
  if (ok) return FV_OK;
  fv_tile_plan_free(dst);
  return fv_fail(err, FV_ERR_NOMEM, "tile plan: out of memory");
}

void fv_tile_plan_drop_chain(fv_tile_plan *tp, int c) {
  if (c < 0 || c >= tp->num_chains) return;
  fv_tile_chain *ch = &tp->chains[c];
  tp->extra_macs -= ch->extra_macs;
  free(ch->nodes), free(ch->tensors), free(ch->row0), free(ch->row1);
  memmove(ch, ch + 1, (size_t)(tp->num_chains - c - 1) * sizeof *ch);
  tp->num_chains--;
  /* node_chain covers every node index the schedule names */
  for (int s = 0; s < tp->num_steps; s++) {
    int *nc = &tp->node_chain[tp->steps[s]];
    if (*nc == c) *nc = -1;
    else if (*nc > c) (*nc)--;
  }
}

/* Orders units (chains, single nodes) topologically, each unit contiguous,
 * the ready unit whose earliest node comes first in the array first. */
static int schedule(const fv_graph *g, const uses *u, const int *unit, int num_units, fv_tile_plan *tp) {
  int *key = malloc((size_t)num_units * sizeof *key), *deps = calloc((size_t)num_units, sizeof *deps);
  char *done = calloc((size_t)num_units, 1);
  int ok = key && deps && done;
  for (int i = 0; ok && i < num_units; i++) key[i] = INT_MAX;
  for (int v = 0; ok && v < g->num_nodes; v++) {
    if (g->nodes[v].dead) continue;
    if (v < key[unit[v]]) key[unit[v]] = v;
    const fv_node *n = &g->nodes[v];
    for (int k = 0; k < n->num_inputs; k++) {
      if (!is_first_use(g, n, k)) continue;
      int p = producer_of(u, storage(g, n->inputs[k]));
      if (p >= 0 && unit[p] != unit[v]) deps[unit[v]]++;
    }
  }
  tp->num_steps = 0;
  for (int round = 0; ok && round < num_units; round++) {
    int best = -1;
    for (int i = 0; i < num_units; i++)
      if (!done[i] && deps[i] == 0 && (best < 0 || key[i] < key[best])) best = i;
    if (best < 0) { ok = 0; break; }  /* a cycle: cannot happen with convex chains */
    done[best] = 1;
    for (int v = 0; v < g->num_nodes; v++) {
      if (g->nodes[v].dead || unit[v] != best) continue;
      tp->node_step[v] = tp->num_steps;
      tp->steps[tp->num_steps++] = v;
      const fv_node *n = &g->nodes[v];
      for (int o = 0; o < n->num_outputs; o++) {
        int t = storage(g, n->outputs[o]);
        if (t < 0) continue;
        for (int j = u->start[t]; j < u->start[t + 1]; j++)
          if (unit[u->list[j]] != best) deps[unit[u->list[j]]]--;
      }
    }
  }
  free(key);
  free(deps);
  free(done);
  return ok ? 0 : -1;
}

/* Grows chains in array order: a row-local node joins the chain of each
 * row-local producer as long as the union stays convex (and within o->span:
 * hmin, hmax per chain label).  label[v]: v's chain, -1 when in none. */
static void grow_chains(const fv_graph *g, const fv_tile_opts *o, const uses *u, int *label, int *hmin, int *hmax,
                        char *in, int *stack, char *seen) {
  int N = g->num_nodes;
  for (int v = 0; v < N && !o->no_chains; v++) {
    const fv_node *n = &g->nodes[v];
    if (n->dead || !row_local(g, n) || (o->can_band && !o->can_band(g, (int)(n - g->nodes), o->board))) continue;
    height_range(g, n, &hmin[v], &hmax[v]);
    if (o->span > 0 && halvings(hmax[v], hmin[v]) > o->span - 1) continue;
    label[v] = v;
    for (int k = 0; k < n->num_inputs; k++) {
      int x = storage(g, n->inputs[k]);
      int p = producer_of(u, x);
      if (p < 0 || label[p] < 0 || label[p] == v) continue;
      int other = label[p];
      const int lo = hmin[other] < hmin[v] ? hmin[other] : hmin[v], hi = hmax[other] > hmax[v] ? hmax[other] : hmax[v];
      if (o->span > 0 && halvings(hi, lo) > o->span - 1) continue;
      for (int q = 0; q < N; q++) in[q] = label[q] == v || label[q] == other;
      if (!convex(g, u, in, stack, seen)) continue;
      for (int q = 0; q < N; q++)
        if (label[q] == other) label[q] = v;
      hmin[v] = lo, hmax[v] = hi;
    }
  }
}

/* Units: chain labels first, then every other node on its own; their number. */
static int assign_units(const fv_graph *g, const int *label, int *unit) {
  int N = g->num_nodes, num_units = 0;
  for (int v = 0; v < N; v++) unit[v] = -1;
  for (int v = 0; v < N; v++) {
    if (g->nodes[v].dead || unit[v] >= 0) continue;
    int id = num_units++;
    if (label[v] < 0) { unit[v] = id; continue; }
    for (int q = v; q < N; q++)
      if (label[q] == label[v]) unit[q] = id;
  }
  return num_units;
}

fv_status fv_tile_plan_build(const fv_graph *g, const fv_tile_opts *o, fv_tile_plan *tp, fv_error *err) {
  memset(tp, 0, sizeof *tp);
  if (!o || !o->elem_size) return fv_fail(err, FV_ERR_ARG, "tile plan: element sizes are required");
  tp->budget = o->budget > 0 ? o->budget : o->board ? (int64_t)o->board->l2_kb * 1024 / 2 : DEFAULT_BUDGET;
  tp->max_recompute = o->max_recompute > 0 ? o->max_recompute : FV_TILE_MAX_RECOMPUTE;
  tp->budget_l3 = o->board && o->board->l3_kb > 0 ? (int64_t)o->board->l3_kb * 1024 / 2 : 0;
  if (tp->budget_l3 <= tp->budget) tp->budget_l3 = 0;
  int N = g->num_nodes;
  uses u = {0};
  int *label = malloc(((size_t)N + 1) * sizeof *label), *stack = malloc(((size_t)N + 1) * sizeof *stack);
  int *unit = malloc(((size_t)N + 1) * sizeof *unit);
  int *hmin = malloc(((size_t)N + 1) * sizeof *hmin), *hmax = malloc(((size_t)N + 1) * sizeof *hmax);
  char *in = calloc((size_t)N + 1, 1), *seen = calloc((size_t)N + 1, 1);
  tp->steps = malloc(((size_t)N + 1) * sizeof *tp->steps);
  tp->node_step = malloc(((size_t)N + 1) * sizeof *tp->node_step);
  tp->node_chain = malloc(((size_t)N + 1) * sizeof *tp->node_chain);
  fv_status st = FV_OK;
  chain_work w = {0};
  if (!label || !stack || !unit || !hmin || !hmax || !in || !seen || !tp->steps || !tp->node_step || !tp->node_chain ||
      uses_build(g, &u)) {
    st = fv_fail(err, FV_ERR_NOMEM, "%s: tile plan: out of memory", g->path);
    goto done;
  }
  for (int v = 0; v < N; v++) label[v] = -1, tp->node_step[v] = -1, tp->node_chain[v] = -1;
  grow_chains(g, o, &u, label, hmin, hmax, in, stack, seen);
  int num_units = assign_units(g, label, unit);
  if (schedule(g, &u, unit, num_units, tp)) {
    st = fv_fail(err, FV_ERR_UNSUPPORTED, "%s: tile plan: the graph has a cycle", g->path);
    goto done;
  }
  for (int i = 0; i < g->num_nodes; i++) tp->total_macs += g->nodes[i].dead ? 0 : g->nodes[i].macs;
  tp->chains = calloc((size_t)N + 1, sizeof *tp->chains);
  w.ns = malloc(((size_t)N + 1) * sizeof *w.ns);
  if (!tp->chains || !w.ns) {
    st = fv_fail(err, FV_ERR_NOMEM, "%s: tile plan: out of memory", g->path);
    goto done;
  }
  /* chains in schedule order */
  for (int s = 0; s < tp->num_steps; s++) {
    int v = tp->steps[s];
    if (label[v] < 0 || (s > 0 && label[tp->steps[s - 1]] == label[v])) continue;
    int id = label[v], count = 0;
    while (s + count < tp->num_steps && label[tp->steps[s + count]] == id) count++;
    if (count < 2) continue;
    fv_tile_chain *c = &tp->chains[tp->num_chains];
    c->nodes = malloc((size_t)count * sizeof *c->nodes);
    c->tensors = malloc((size_t)count * (FV_NODE_MAX_INPUTS + 1) * sizeof *c->tensors);
    if (!c->nodes || !c->tensors) {
      free(c->nodes), free(c->tensors), c->nodes = NULL, c->tensors = NULL;
      st = fv_fail(err, FV_ERR_NOMEM, "%s: tile plan: out of memory", g->path);
      goto done;
    }
    c->num_nodes = count;
    c->first_step = s, c->last_step = s + count - 1;
    for (int j = 0; j < count; j++) c->nodes[j] = tp->steps[s + j];
    if (!describe_chain(g, o->elem_size, &u, label, id, c, w.ns, tp->node_step)) {
      free(c->nodes), free(c->tensors);
      memset(c, 0, sizeof *c);
      continue;
    }
    c->ref_height = 1;
    for (int k = 0; k < c->num_tensors; k++)
      if (c->tensors[k].kind != FV_TILE_FULL_IN && c->tensors[k].height > c->ref_height)
        c->ref_height = c->tensors[k].height;
    for (int j = 0; j < count; j++) c->macs += g->nodes[c->nodes[j]].macs;
    size_t cells = (size_t)c->ref_height * (size_t)c->num_tensors + 1;
    free(w.r0), free(w.r1);
    w.r0 = malloc(cells * sizeof *w.r0);
    w.r1 = malloc(cells * sizeof *w.r1);
    if (!w.r0 || !w.r1) {
      st = fv_fail(err, FV_ERR_NOMEM, "%s: tile plan: out of memory", g->path);
      tp->num_chains++;
      goto done;
    }
    tp->num_chains++;
    if ((st = plan_chain(g, o, tp, c, &w, err))) goto done;
    if (c->num_bands == 1 && o->band_rows <= 0) {
      /* one band is layer-by-layer execution: nothing to plan */
      tp->num_chains--;
      free(c->nodes), free(c->tensors), free(c->row0), free(c->row1);
      memset(c, 0, sizeof *c);
      continue;
    }
    for (int j = 0; j < count; j++) tp->node_chain[c->nodes[j]] = tp->num_chains - 1;
    tp->extra_macs += c->extra_macs;
  }
done:
  free(w.ns), free(w.r0), free(w.r1);
  uses_free(&u);
  free(label), free(stack), free(unit), free(hmin), free(hmax), free(in), free(seen);
  if (st) fv_tile_plan_free(tp);
  return st;
}
