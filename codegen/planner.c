/* Memory planning (see planner.h and docs/memory-planning.md). */
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "planner.h"

/* ======================================================================
 * Placement of intervals
 * ====================================================================== */

const char *fv_strategy_name(fv_strategy s) {
  switch (s) {
  case FV_STRATEGY_GREEDY_SIZE: return "greedy-size";
  case FV_STRATEGY_GREEDY_BREADTH: return "greedy-breadth";
  case FV_STRATEGY_GREEDY_CONFLICTS: return "greedy-conflicts";
  case FV_STRATEGY_FIRST_USE: return "first-use";
  case FV_STRATEGY_SEARCH: return "hill-climb";
  default: return "?";
  }
}

static int64_t align_up(int64_t v, int64_t a) { return (v + a - 1) / a * a; }

static int overlaps(int f1, int l1, int f2, int l2) { return f1 <= l2 && f2 <= l1; }

/* The state a placement shares between strategies: aligned sizes and, per
 * item, the items it overlaps in time. */
typedef struct placer {
  int n;
  const fv_arena_item *items;
  int64_t *size;          /* aligned */
  int *adj_start, *adj;   /* CSR of time conflicts */
  int64_t *off;           /* offsets of the placement being built */
  char *placed;
  int *nb;                /* scratch: placed neighbours, by offset */
} placer;

static void placer_free(placer *pl) {
  free(pl->size), free(pl->adj_start), free(pl->adj), free(pl->off), free(pl->placed), free(pl->nb);
}

static int placer_init(placer *pl, const fv_arena_item *items, int n, int64_t align) {
  memset(pl, 0, sizeof *pl);
  pl->n = n, pl->items = items;
  size_t m = (size_t)n + 1;
  pl->size = malloc(m * sizeof *pl->size);
  pl->adj_start = calloc(m + 1, sizeof *pl->adj_start);
  pl->off = malloc(m * sizeof *pl->off);
  pl->placed = malloc(m);
  pl->nb = malloc(m * sizeof *pl->nb);
  if (!pl->size || !pl->adj_start || !pl->off || !pl->placed || !pl->nb) return -1;
  size_t edges = 0;
  for (int i = 0; i < n; i++) {
    pl->size[i] = align_up(items[i].size > 0 ? items[i].size : 0, align);
    for (int j = 0; j < n; j++)
      if (j != i && overlaps(items[i].first, items[i].last, items[j].first, items[j].last)) edges++;
  }
  pl->adj = malloc((edges + 1) * sizeof *pl->adj);
  if (!pl->adj) return -1;
  size_t e = 0;
  for (int i = 0; i < n; i++) {
    pl->adj_start[i] = (int)e;
    for (int j = 0; j < n; j++)
      if (j != i && overlaps(items[i].first, items[i].last, items[j].first, items[j].last)) pl->adj[e++] = j;
  }
  pl->adj_start[n] = (int)e;
  return 0;
}

/* First fit in `order`: each item at the lowest offset where it does not
 * touch an already placed item it overlaps in time.  Returns the arena size. */
static int64_t place(placer *pl, const int *order) {
  int64_t top = 0;
  memset(pl->placed, 0, (size_t)pl->n);
  for (int q = 0; q < pl->n; q++) {
    int i = order[q], k = 0;
    for (int e = pl->adj_start[i]; e < pl->adj_start[i + 1]; e++) {
      int j = pl->adj[e];
      if (!pl->placed[j] || pl->size[j] == 0) continue;
      /* insertion by offset: neighbour lists are short */
      int at = k++;
      while (at > 0 && pl->off[pl->nb[at - 1]] > pl->off[j]) pl->nb[at] = pl->nb[at - 1], at--;
      pl->nb[at] = j;
    }
    int64_t cur = 0;
    if (pl->size[i] > 0)
      for (int a = 0; a < k; a++) {
        int j = pl->nb[a];
        if (pl->off[j] >= cur + pl->size[i]) break;
        if (pl->off[j] + pl->size[j] > cur) cur = pl->off[j] + pl->size[j];
      }
    pl->off[i] = cur;
    pl->placed[i] = 1;
    if (cur + pl->size[i] > top) top = cur + pl->size[i];
  }
  return top;
}

/* Sort keys for the greedy orders; ties by index keep them deterministic. */
typedef struct sort_key {
  int64_t k1, k2, k3;
  int index;
} sort_key;

static int cmp_key(const void *a, const void *b) {
  const sort_key *x = a, *y = b;
  if (x->k1 != y->k1) return x->k1 > y->k1 ? -1 : 1;
  if (x->k2 != y->k2) return x->k2 > y->k2 ? -1 : 1;
  if (x->k3 != y->k3) return x->k3 > y->k3 ? -1 : 1;
  return x->index - y->index;
}

/* Live aligned bytes at step s. */
static int64_t live_at(const placer *pl, int s) {
  int64_t sum = 0;
  for (int j = 0; j < pl->n; j++)
    if (pl->items[j].first <= s && s <= pl->items[j].last) sum += pl->size[j];
  return sum;
}

static void greedy_order(const placer *pl, fv_strategy s, int *order, sort_key *keys) {
  int n = pl->n;
  const fv_arena_item *it = pl->items;
  if (s == FV_STRATEGY_GREEDY_BREADTH) {
    /* steps (the distinct first-use points, where the live sum peaks) by
     * their live bytes; at each, its unplaced live buffers by size */
    for (int i = 0; i < n; i++) keys[i] = (sort_key){live_at(pl, it[i].first), -it[i].first, 0, i};
    qsort(keys, (size_t)n, sizeof *keys, cmp_key);
    char *taken = calloc((size_t)n + 1, 1);
    sort_key *group = malloc(((size_t)n + 1) * sizeof *group);
    int q = 0;
    if (!taken || !group) {
      for (int i = 0; i < n; i++) order[i] = i;
      free(taken), free(group);
      return;
    }
    for (int a = 0; a < n; a++) {
      int step = it[keys[a].index].first, k = 0;
      if (a > 0 && it[keys[a - 1].index].first == step) continue;
      for (int j = 0; j < n; j++)
        if (!taken[j] && it[j].first <= step && step <= it[j].last) group[k++] = (sort_key){pl->size[j], -it[j].first, 0, j};
      qsort(group, (size_t)k, sizeof *group, cmp_key);
      for (int j = 0; j < k; j++) taken[group[j].index] = 1, order[q++] = group[j].index;
    }
    for (int j = 0; j < n; j++)
      if (!taken[j]) order[q++] = j;
    free(taken), free(group);
    return;
  }
  for (int i = 0; i < n; i++) {
    int64_t conflicts = pl->adj_start[i + 1] - pl->adj_start[i];
    switch (s) {
    case FV_STRATEGY_GREEDY_CONFLICTS: keys[i] = (sort_key){conflicts, pl->size[i], -it[i].first, i}; break;
    case FV_STRATEGY_FIRST_USE: keys[i] = (sort_key){-it[i].first, pl->size[i], it[i].last, i}; break;
    default: keys[i] = (sort_key){pl->size[i], -it[i].first, 0, i}; break;
    }
  }
  qsort(keys, (size_t)n, sizeof *keys, cmp_key);
  for (int i = 0; i < n; i++) order[i] = keys[i].index;
}

int64_t fv_arena_lower_bound(const fv_arena_item *items, int n, int64_t align) {
  if (align <= 0) align = FV_PLAN_ALIGN;
  int64_t best = 0;
  for (int i = 0; i < n; i++) {
    int64_t sum = 0;
    for (int j = 0; j < n; j++)
      if (items[j].first <= items[i].first && items[i].first <= items[j].last)
        sum += align_up(items[j].size > 0 ? items[j].size : 0, align);
    if (sum > best) best = sum;
  }
  return best;
}

/* xorshift64*: the same sequence on every libc. */
static uint64_t rng_next(uint64_t *s) {
  *s ^= *s >> 12;
  *s ^= *s << 25;
  *s ^= *s >> 27;
  return *s * 2685821657736338717ull;
}
static int rng_below(uint64_t *s, int n) { return (int)((rng_next(s) >> 33) % (uint64_t)n); }

static double now_ms(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec * 1e-6;
}

/* Hill climbing over the placement order: swap two items or move one, keep
 * the change unless the arena grows (equal moves let it cross plateaus);
 * after a long stall restart from the best order, shaken.  Stops at the
 * lower bound, after max_evals placements or max_work item placements. */
static int64_t search(placer *pl, int *best_order, int64_t best, int64_t lower, const fv_search_opts *o,
                      int *evals_out) {
  int n = pl->n, evals = 0;
  int max_evals = o && o->max_evals ? o->max_evals : 4000;
  int64_t max_work = o && o->max_work > 0 ? o->max_work : 500000;
  uint64_t rng = o && o->seed ? o->seed : 0x243F6A8885A308D3ull;
  int *cur = malloc(((size_t)n + 1) * sizeof *cur), *cand = malloc(((size_t)n + 1) * sizeof *cand);
  if (!cur || !cand || n < 2 || max_evals < 0 || best <= lower) {
    free(cur), free(cand);
    *evals_out = 0;
    return best;
  }
  memcpy(cur, best_order, (size_t)n * sizeof *cur);
  int64_t cur_size = best;
  int stall = 0, stall_limit = 20 * n + 50;
  while (evals < max_evals && (int64_t)evals * n < max_work && best > lower) {
    memcpy(cand, cur, (size_t)n * sizeof *cand);
    int i = rng_below(&rng, n), j = rng_below(&rng, n);
    if (i == j) j = (j + 1) % n;
    if (rng_next(&rng) >> 63) {
      int t = cand[i];
      cand[i] = cand[j], cand[j] = t;
    } else { /* move the item at i to position j */
      int t = cand[i];
      if (i < j) memmove(cand + i, cand + i + 1, (size_t)(j - i) * sizeof *cand);
      else memmove(cand + j + 1, cand + j, (size_t)(i - j) * sizeof *cand);
      cand[j] = t;
    }
    int64_t size = place(pl, cand);
    evals++;
    if (size <= cur_size) {
      int *t = cur;
      cur = cand, cand = t;
      stall = size < cur_size ? 0 : stall + 1;
      cur_size = size;
      if (size < best) best = size, memcpy(best_order, cur, (size_t)n * sizeof *cur);
    } else {
      stall++;
    }
    if (stall > stall_limit) {
      memcpy(cur, best_order, (size_t)n * sizeof *cur);
      for (int k = 0; k < 1 + n / 8; k++) {
        int a = rng_below(&rng, n), b = rng_below(&rng, n), t = cur[a];
        cur[a] = cur[b], cur[b] = t;
      }
      cur_size = place(pl, cur);
      evals++;
      stall = 0;
    }
  }
  free(cur), free(cand);
  *evals_out = evals;
  return best;
}

fv_status fv_arena_plan(fv_arena_item *items, int n, int64_t align, unsigned mask, const fv_search_opts *o,
                        fv_arena_result *r, fv_error *err) {
  double t0 = now_ms();
  if (align <= 0) align = FV_PLAN_ALIGN;
  if (!mask) mask = (1u << FV_STRATEGY_COUNT) - 1;
  memset(r, 0, sizeof *r);
  for (int s = 0; s < FV_STRATEGY_COUNT; s++) r->size[s] = -1;
  r->lower_bound = fv_arena_lower_bound(items, n, align);
  for (int i = 0; i < n; i++)
    if (items[i].first > items[i].last || items[i].size < 0)
      return fv_fail(err, FV_ERR_ARG, "arena plan: item %d has live range [%d, %d] and size %lld", i, items[i].first,
                     items[i].last, (long long)items[i].size);
  if (n == 0) {
    r->best = FV_STRATEGY_GREEDY_SIZE;
    for (int s = 0; s < FV_STRATEGY_COUNT; s++)
      if (mask >> s & 1) r->size[s] = 0;
    return FV_OK;
  }
  placer pl;
  int *order = malloc((size_t)n * sizeof *order), *best_order = malloc((size_t)n * sizeof *best_order);
  sort_key *keys = malloc((size_t)n * sizeof *keys);
  if (placer_init(&pl, items, n, align) || !order || !best_order || !keys) {
    placer_free(&pl), free(order), free(best_order), free(keys);
    return fv_fail(err, FV_ERR_NOMEM, "arena plan: out of memory");
  }
  int64_t best = -1;
  for (int s = 0; s < FV_STRATEGY_SEARCH; s++) {
    if (!(mask >> s & 1)) continue;
    greedy_order(&pl, (fv_strategy)s, order, keys);
    r->size[s] = place(&pl, order);
    if (best < 0 || r->size[s] < best) best = r->size[s], r->best = (fv_strategy)s, memcpy(best_order, order, (size_t)n * sizeof *order);
  }
  if (mask >> FV_STRATEGY_SEARCH & 1) {
    if (best < 0) { /* search alone: start from greedy-by-size */
      greedy_order(&pl, FV_STRATEGY_GREEDY_SIZE, best_order, keys);
      best = place(&pl, best_order);
      r->best = FV_STRATEGY_SEARCH;
    }
    int64_t found = search(&pl, best_order, best, r->lower_bound, o, &r->evals);
    r->size[FV_STRATEGY_SEARCH] = found;
    if (found < best) best = found, r->best = FV_STRATEGY_SEARCH;
  }
  place(&pl, best_order);
  for (int i = 0; i < n; i++) items[i].offset = pl.off[i];
  placer_free(&pl), free(order), free(best_order), free(keys);
  r->ms = now_ms() - t0;
  return FV_OK;
}

/* ======================================================================
 * A graph's memory plan
 * ====================================================================== */

static int root(const fv_graph *g, int t) { return t < 0 ? -1 : fv_graph_storage(g, t); }

static int is_const(const fv_graph *g, int t) { return g->tensors[t].data != NULL; }

static int64_t tensor_bytes(const fv_graph *g, const int *elem_size, int t) {
  int64_t c = fv_tensor_count(&g->tensors[t]);
  return (c > 0 ? c : 0) * elem_size[t];
}

static int is_graph_input(const fv_graph *g, int t) {
  for (int i = 0; i < g->num_inputs; i++)
    if (root(g, g->inputs[i]) == t) return 1;
  return 0;
}

static int is_output(const fv_graph *g, int t) {
  for (int i = 0; i < g->num_outputs; i++)
    if (root(g, g->outputs[i]) == t) return 1;
  return 0;
}

/* The state pair t belongs to, as input (side 0) or output (side 1); -1. */
static int state_pair(const fv_graph *g, int t, int *side) {
  for (int i = 0; i < g->num_states; i++) {
    if (root(g, g->states[i].input) == t) { *side = 0; return i; }
    if (root(g, g->states[i].output) == t) { *side = 1; return i; }
  }
  return -1;
}

/* Producer of every tensor among the live nodes, -1 for none; 1 when two
 * live nodes write the same tensor.  (fv_tensor.producer can name a dead
 * fused activation node that shares its Conv's output.) */
static int live_producers(const fv_graph *g, int *prod) {
  int clash = 0;
  for (int t = 0; t < g->num_tensors; t++) prod[t] = -1;
  for (int i = 0; i < g->num_nodes; i++)
    for (int o = 0; !g->nodes[i].dead && o < g->nodes[i].num_outputs; o++) {
      int t = root(g, g->nodes[i].outputs[o]);
      if (t < 0) continue;
      if (prod[t] >= 0) clash = 1;
      else prod[t] = i;
    }
  return clash;
}

void fv_plan_elem_sizes(const fv_graph *g, int act_bytes, int *elem_size) {
  for (int t = 0; t < g->num_tensors; t++) {
    int side;
    int boundary = (is_graph_input(g, t) || is_output(g, t)) && state_pair(g, t, &side) < 0;
    elem_size[t] = boundary ? 4 : act_bytes;
  }
}

void fv_plan_elem_sizes_from_storage(const fv_graph *g, int *elem_size) {
  for (int t = 0; t < g->num_tensors; t++) {
    fv_storage s = g->tensors[t].storage;
    elem_size[t] = s == FV_STORE_S8 ? 1 : s == FV_STORE_F16 ? 2 : 4;
  }
}

/* Ops whose output element i depends only on element i of each input, and
 * which write it after reading it: INPLACE in ops.def. */
static int elementwise(const fv_node *n) { return (fv_op_traits_of(n->op)->flags & FV_OPF_INPLACE) != 0; }

int fv_plan_inplace_ok(const fv_graph *g, const int *elem_size, const fv_node *n, int k) {
  if (!elementwise(n) || n->num_outputs < 1 || k < 0 || k >= n->num_inputs) return 0;
  for (int o = 1; o < n->num_outputs; o++)
    if (n->outputs[o] >= 0) return 0;
  int x = root(g, n->inputs[k]), y = root(g, n->outputs[0]);
  if (x < 0 || y < 0 || x == y || is_const(g, x)) return 0;
  /* y[i] = f(x[i], ...) reads element i before writing it; a broadcast
   * input would be read again after its bytes were overwritten */
  return fv_tensor_count(&g->tensors[x]) == fv_tensor_count(&g->tensors[y]) && elem_size[x] == elem_size[y];
}

void fv_mem_plan_free(fv_mem_plan *p) {
  free(p->steps), free(p->node_step), free(p->bufs), free(p->tensor_buf), free(p->tensor_band), free(p->live);
  free(p->elem_size);
  memset(p, 0, sizeof *p);
}

/* The kind of t in the chain node v belongs to, or -1. */
static int chain_kind(const fv_tile_plan *tp, int v, int t) {
  if (!tp || v < 0 || tp->node_chain[v] < 0) return -1;
  const fv_tile_chain *c = &tp->chains[tp->node_chain[v]];
  int k = fv_tile_find(c, t);
  return k < 0 ? -1 : (int)c->tensors[k].kind;
}

/* The chain whose band buffer holds t when node v uses it, or -1. */
static int band_chain(const fv_tile_plan *tp, int v, int t) {
  int kind = chain_kind(tp, v, t);
  return kind == FV_TILE_BAND || kind == FV_TILE_BOTH ? tp->node_chain[v] : -1;
}

/* Whether x and y have the same row interval in every band of chain c. */
static int same_rows(const fv_tile_chain *c, int x, int y) {
  int kx = fv_tile_find(c, x), ky = fv_tile_find(c, y);
  if (kx < 0 || ky < 0) return 0;
  for (int b = 0; b < c->num_bands; b++) {
    size_t ix = (size_t)b * c->num_tensors + kx, iy = (size_t)b * c->num_tensors + ky;
    if (c->row0[ix] != c->row0[iy] || c->row1[ix] != c->row1[iy]) return 0;
  }
  return 1;
}

/* Rows of a state output that band b cannot write into the shared slot yet
 * because a later band still reads them from the state input: the hold
 * scheme of planner.h.  Returns the most rows held, or -1 when rows held
 * by band b would still be needed after band b + 1 (the scheme holds one
 * band's rows at a time). */
static int hold_rows(const fv_tile_chain *c, int kin, int kout) {
  int N = c->num_bands, T = c->num_tensors, most = 0;
  const fv_tile_tensor *out = &c->tensors[kout];
  for (int b = 0; b < N; b++) {
    int p0, p1;
    fv_tile_share(out->height, N, b, &p0, &p1);
    int first_later = p1;
    for (int j = b + 1; j < N; j++) {
      size_t i = (size_t)j * T + kin;
      if (c->row0[i] < c->row1[i] && c->row0[i] < first_later) first_later = c->row0[i];
    }
    int d0 = first_later > p0 ? first_later : p0;
    if (d0 >= p1) continue;
    if (p1 - d0 > most) most = p1 - d0;
    for (int j = b + 2; j < N; j++) {
      size_t i = (size_t)j * T + kin;
      if (c->row0[i] < c->row1[i] && c->row0[i] < p1 && d0 < c->row1[i]) return -1;
    }
  }
  return most;
}

typedef struct span {
  int first, last; /* -1 when never used */
} span;

static void stretch(span *sp, int a, int b) {
  if (sp->first < 0 || a < sp->first) sp->first = a;
  if (b > sp->last) sp->last = b;
}

/* Where every whole tensor is used: its producer's and consumers' steps,
 * stretched over the span of each chain that writes it (every band writes
 * its share) or reads it (every band reads rows); graph inputs from step 0,
 * outputs to the last step.  Uses through band buffers do not count. */
static void use_spans(const fv_graph *g, const fv_tile_plan *tp, const int *steps, int S, span *sp) {
  for (int t = 0; t < g->num_tensors; t++) sp[t].first = sp[t].last = -1;
  for (int s = 0; s < S; s++) {
    int v = steps[s];
    const fv_node *n = &g->nodes[v];
    int c = tp ? tp->node_chain[v] : -1;
    int c0 = c >= 0 ? tp->chains[c].first_step : s, c1 = c >= 0 ? tp->chains[c].last_step : s;
    for (int o = 0; o < n->num_outputs; o++) {
      int t = root(g, n->outputs[o]);
      if (t < 0 || is_const(g, t) || chain_kind(tp, v, t) == FV_TILE_BAND) continue;
      stretch(&sp[t], c0, c1);
    }
    for (int k = 0; k < n->num_inputs; k++) {
      int t = root(g, n->inputs[k]);
      if (t < 0 || is_const(g, t) || band_chain(tp, v, t) >= 0) continue;
      stretch(&sp[t], s, c1);
    }
  }
  for (int i = 0; i < g->num_inputs; i++) {
    int t = root(g, g->inputs[i]);
    if (t >= 0 && sp[t].first >= 0) sp[t].first = 0;
  }
  for (int i = 0; i < g->num_outputs; i++) {
    int t = root(g, g->outputs[i]);
    if (t >= 0 && sp[t].first >= 0) sp[t].last = S - 1;
  }
}

static int add_buf(fv_mem_plan *p, int cap, int tensor, fv_buf_kind kind, fv_region region, int first, int last,
                   int64_t bytes) {
  if (p->num_bufs >= cap) return -1;
  fv_mem_buf *b = &p->bufs[p->num_bufs];
  memset(b, 0, sizeof *b);
  b->tensor = tensor, b->kind = kind, b->region = region;
  b->first = first, b->last = last, b->bytes = bytes;
  b->inplace_of = -1, b->chain = -1, b->hold = -1;
  return p->num_bufs++;
}

static int find_set(int *parent, int i) {
  while (parent[i] != i) i = parent[i] = parent[parent[i]];
  return i;
}

/* The schedule: o->order, else the tile plan's steps, else the live nodes in
 * graph order; every live node exactly once. */
static fv_status plan_schedule(const fv_graph *g, const fv_mem_opts *o, const fv_tile_plan *tp, fv_mem_plan *p,
                               fv_error *err) {
  int N = g->num_nodes;
  const int *order = o->order ? o->order : tp ? tp->steps : NULL;
  int num_order = o->order ? o->num_order : tp ? tp->num_steps : 0;
  if (order) {
    for (int s = 0; s < num_order; s++) {
      int v = order[s];
      if (v < 0 || v >= N || g->nodes[v].dead || p->node_step[v] >= 0)
        return fv_fail(err, FV_ERR_ARG, "%s: memory plan: schedule entry %d (node %d) is not a live node once", g->path, s, v);
      p->node_step[v] = p->num_steps;
      p->steps[p->num_steps++] = v;
    }
  } else {
    for (int v = 0; v < N; v++)
      if (!g->nodes[v].dead) p->node_step[v] = p->num_steps, p->steps[p->num_steps++] = v;
  }
  for (int v = 0; v < N; v++)
    if (!g->nodes[v].dead && p->node_step[v] < 0)
      return fv_fail(err, FV_ERR_ARG, "%s: memory plan: node \"%s\" is missing from the schedule", g->path, g->nodes[v].name);
  return FV_OK;
}

/* One buffer per whole tensor that is used (or a state); -1 when out of room. */
static int plan_whole_tensors(const fv_graph *g, const fv_mem_opts *o, const span *sp, int cap, fv_mem_plan *p) {
  int S = p->num_steps;
  for (int t = 0; t < g->num_tensors; t++) {
    int side, pair = state_pair(g, t, &side);
    if (root(g, t) != t || is_const(g, t) || (sp[t].first < 0 && pair < 0)) continue;
    fv_region region = FV_REGION_ARENA;
    if (pair >= 0) region = FV_REGION_STATE;
    else if (o->io_caller && (is_graph_input(g, t) || is_output(g, t))) region = FV_REGION_IO;
    int first = sp[t].first, last = sp[t].last;
    if (region == FV_REGION_STATE) first = 0, last = S > 0 ? S - 1 : 0;
    int b = add_buf(p, cap, t, FV_BUF_TENSOR, region, first, last, tensor_bytes(g, o->elem_size, t));
    if (b < 0) return -1;
    p->tensor_buf[t] = b;
  }
  return 0;
}

/* One buffer per band tensor of each chain; -1 when out of room. */
static int plan_band_buffers(const fv_tile_plan *tp, int cap, fv_mem_plan *p) {
  for (int c = 0; tp && c < tp->num_chains; c++) {
    const fv_tile_chain *ch = &tp->chains[c];
    for (int k = 0; k < ch->num_tensors; k++) {
      const fv_tile_tensor *tt = &ch->tensors[k];
      if (tt->kind != FV_TILE_BAND && tt->kind != FV_TILE_BOTH) continue;
      int b = add_buf(p, cap, tt->tensor, FV_BUF_BAND, FV_REGION_ARENA, tt->first_step, tt->last_step,
                      (int64_t)tt->rows * tt->row_bytes);
      if (b < 0) return -1;
      p->bufs[b].chain = c, p->bufs[b].rows = tt->rows;
      p->tensor_band[tt->tensor] = b;
    }
  }
  return 0;
}

/* Whether the chain that writes state output `out` (through node prod) may
 * write it over state input `in`: 1 with *held set to its hold buffer (or -1),
 * 0 when not, -1 when out of room. */
static int state_inplace_in_chain(const fv_graph *g, const fv_tile_plan *tp, int cap, int in, int out, int prod,
                                  fv_mem_plan *p, int *held) {
  const int S = p->num_steps, ps = p->node_step[prod];
  const fv_tile_chain *ch = &tp->chains[tp->node_chain[prod]];
  int kin = fv_tile_find(ch, in), kout = fv_tile_find(ch, out), ok = kin >= 0 && kout >= 0;
  ok = ok && ch->tensors[kin].kind == FV_TILE_FULL_IN && ch->tensors[kin].height == ch->tensors[kout].height;
  /* reads of the input from the chain's start on: in the chain, before the output's step */
  for (int s = ch->first_step; ok && s < S; s++) {
    const fv_node *n = &g->nodes[p->steps[s]];
    for (int k = 0; k < n->num_inputs; k++)
      if (root(g, n->inputs[k]) == in && (s >= ps || tp->node_chain[p->steps[s]] != tp->node_chain[prod])) ok = 0;
  }
  int rows = ok ? hold_rows(ch, kin, kout) : -1;
  if (rows < 0) return 0;
  if (rows > 0) {
    *held = add_buf(p, cap, out, FV_BUF_HOLD, FV_REGION_ARENA, ch->first_step, ch->last_step,
                    (int64_t)rows * ch->tensors[kout].row_bytes);
    if (*held < 0) return -1;
    p->bufs[*held].chain = tp->node_chain[prod], p->bufs[*held].rows = rows;
  }
  return 1;
}

/* The state slot of pair i: the output written over the input where it can
 * be, else computed in the arena and copied in; -1 when out of room. */
static int plan_state_pair(const fv_graph *g, const fv_tile_plan *tp, const int *elem, const span *sp,
                           const int *prods, int cap, int i, fv_mem_plan *p) {
  const int S = p->num_steps;
  int in = root(g, g->states[i].input), out = root(g, g->states[i].output);
  int bi = in >= 0 ? p->tensor_buf[in] : -1, bo = out >= 0 ? p->tensor_buf[out] : -1;
  if (bi < 0 || bo < 0 || in == out) { /* a degenerate pair: give what exists a slot of its own */
    int only = bi >= 0 ? bi : bo;
    if (only >= 0) p->bufs[only].offset = p->state_size, p->state_size += align_up(p->bufs[only].bytes, p->align);
    return 0;
  }
  int64_t slot = align_up(p->bufs[bi].bytes > p->bufs[bo].bytes ? p->bufs[bi].bytes : p->bufs[bo].bytes, p->align);
  p->bufs[bi].offset = p->state_size;
  int in_last = sp[in].last, out_first = sp[out].first;
  int prod = prods[out];
  int ps = prod >= 0 ? p->node_step[prod] : -1;
  int inplace = in_last < out_first;
  /* the output's own node may overwrite its input elementwise */
  if (!inplace && prod >= 0 && in_last == out_first && ps == out_first && (!tp || tp->node_chain[prod] < 0))
    for (int k = 0; k < g->nodes[prod].num_inputs; k++)
      if (root(g, g->nodes[prod].inputs[k]) == in && fv_plan_inplace_ok(g, elem, &g->nodes[prod], k)) inplace = 1;
  int held = -1;
  /* bands: the input is read by the chain that writes the output */
  if (!inplace && tp && prod >= 0 && tp->node_chain[prod] >= 0 && p->bufs[bi].bytes == p->bufs[bo].bytes) {
    inplace = state_inplace_in_chain(g, tp, cap, in, out, prod, p, &held);
    if (inplace < 0) return -1;
  }
  if (inplace) {
    p->bufs[bo].offset = p->state_size;
    p->bufs[bo].inplace_of = bi;
    p->bufs[bo].hold = held;
  } else {
    /* computed in the arena, copied into the slot after the last step */
    p->bufs[bo].region = FV_REGION_ARENA;
    p->bufs[bo].first = sp[out].first;
    p->bufs[bo].last = S - 1;
    p->bufs[bo].state_copy = 1;
  }
  p->state_size += slot;
  return 0;
}

/* In place: an elementwise node over an input whose last use it is; -1 when out of memory. */
static int plan_inplace(const fv_graph *g, const fv_tile_plan *tp, const int *elem, fv_mem_plan *p) {
  char *taken = calloc((size_t)p->num_bufs + 1, 1);
  if (!taken) return -1;
  for (int s = 0; s < p->num_steps; s++) {
    int v = p->steps[s];
    const fv_node *n = &g->nodes[v];
    int y = root(g, n->outputs[0]);
    if (y < 0 || is_const(g, y)) continue;
    int cy = band_chain(tp, v, y);
    int Y = cy >= 0 ? p->tensor_band[y] : p->tensor_buf[y];
    if (Y < 0 || p->bufs[Y].region != FV_REGION_ARENA || p->bufs[Y].first != s || p->bufs[Y].inplace_of >= 0) continue;
    for (int k = 0; k < n->num_inputs; k++) {
      int x = root(g, n->inputs[k]);
      if (x < 0 || is_const(g, x) || is_output(g, x) || !fv_plan_inplace_ok(g, elem, n, k)) continue;
      int cx = band_chain(tp, v, x);
      int X = cx >= 0 ? p->tensor_band[x] : p->tensor_buf[x];
      if (X < 0 || taken[X] || cx != cy || p->bufs[X].region != FV_REGION_ARENA || p->bufs[X].last != s ||
          p->bufs[X].bytes != p->bufs[Y].bytes || p->bufs[X].kind != p->bufs[Y].kind)
        continue;
      if (cx >= 0 && !same_rows(&tp->chains[cx], x, y)) continue;
      p->bufs[Y].inplace_of = X;
      taken[X] = 1;
      break;
    }
  }
  free(taken);
  return 0;
}

/* The arena: one item per in-place group, placed by fv_arena_plan; offsets,
 * sizes and the live bytes per step. */
static fv_status plan_arena(const fv_graph *g, const fv_mem_opts *o, fv_mem_plan *p, fv_error *err) {
  int B = p->num_bufs, S = p->num_steps;
  int *parent = malloc(((size_t)B + 1) * sizeof *parent);
  int *group_of = malloc(((size_t)B + 1) * sizeof *group_of);
  fv_arena_item *items = malloc(((size_t)B + 1) * sizeof *items);
  fv_status st = FV_OK;
  if (!parent || !group_of || !items) goto nomem;
  for (int b = 0; b < B; b++) parent[b] = b;
  for (int b = 0; b < B; b++)
    if (p->bufs[b].region == FV_REGION_ARENA && p->bufs[b].inplace_of >= 0)
      parent[find_set(parent, b)] = find_set(parent, p->bufs[b].inplace_of);
  int num_items = 0;
  for (int b = 0; b < B; b++) group_of[b] = -1;
  for (int b = 0; b < B; b++) {
    if (p->bufs[b].region != FV_REGION_ARENA) continue;
    int r = find_set(parent, b);
    if (group_of[r] < 0) {
      group_of[r] = num_items;
      items[num_items++] = (fv_arena_item){p->bufs[b].first, p->bufs[b].last, 0, 0};
    }
    fv_arena_item *it = &items[group_of[r]];
    if (p->bufs[b].first < it->first) it->first = p->bufs[b].first;
    if (p->bufs[b].last > it->last) it->last = p->bufs[b].last;
    if (p->bufs[b].bytes > it->size) it->size = p->bufs[b].bytes;
  }
  if ((st = fv_arena_plan(items, num_items, p->align, o->strategies, &o->search, &p->result, err))) goto done;
  p->arena_size = p->result.size[p->result.best];
  p->lower_bound = p->result.lower_bound;
  for (int b = 0; b < B; b++) {
    fv_mem_buf *bf = &p->bufs[b];
    if (bf->region == FV_REGION_ARENA) bf->offset = items[group_of[find_set(parent, b)]].offset;
    if (bf->region == FV_REGION_IO) p->io_size += bf->bytes;
  }
  p->live = calloc((size_t)S + 1, sizeof *p->live);
  if (!p->live) goto nomem;
  for (int i = 0; i < num_items; i++)
    for (int s = items[i].first; s <= items[i].last && s < S; s++) p->live[s] += align_up(items[i].size, p->align);
  goto done;
nomem:
  st = fv_fail(err, FV_ERR_NOMEM, "%s: memory plan: out of memory", g->path);
done:
  free(parent), free(group_of), free(items);
  return st;
}

fv_status fv_mem_plan_build(const fv_graph *g, const fv_mem_opts *o, fv_mem_plan *p, fv_error *err) {
  memset(p, 0, sizeof *p);
  if (!o || !o->elem_size) return fv_fail(err, FV_ERR_ARG, "memory plan: element sizes are required");
  const fv_tile_plan *tp = o->tiles;
  const int *elem = o->elem_size;
  int N = g->num_nodes, T = g->num_tensors;
  p->align = o->align > 0 ? o->align : FV_PLAN_ALIGN;
  p->tiled = tp != NULL;
  p->steps = malloc(((size_t)N + 1) * sizeof *p->steps);
  p->node_step = malloc(((size_t)N + 1) * sizeof *p->node_step);
  p->tensor_buf = malloc(((size_t)T + 1) * sizeof *p->tensor_buf);
  p->tensor_band = malloc(((size_t)T + 1) * sizeof *p->tensor_band);
  p->elem_size = malloc(((size_t)T + 1) * sizeof *p->elem_size);
  int cap = 2 * T + 2 * g->num_states + 4;
  p->bufs = calloc((size_t)cap, sizeof *p->bufs);
  span *sp = malloc(((size_t)T + 1) * sizeof *sp);
  int *prods = malloc(((size_t)T + 1) * sizeof *prods);
  fv_status st = FV_OK;
  if (!p->steps || !p->node_step || !p->tensor_buf || !p->tensor_band || !p->elem_size || !p->bufs || !sp || !prods)
    goto nomem;
  if (live_producers(g, prods)) {
    st = fv_fail(err, FV_ERR_ARG, "%s: memory plan: two live nodes write one tensor", g->path);
    goto fail;
  }
  memcpy(p->elem_size, elem, (size_t)T * sizeof *p->elem_size);
  for (int v = 0; v < N; v++) p->node_step[v] = -1;
  for (int t = 0; t < T; t++) p->tensor_buf[t] = p->tensor_band[t] = -1;
  if ((st = plan_schedule(g, o, tp, p, err))) goto fail;
  use_spans(g, tp, p->steps, p->num_steps, sp);
  if (plan_whole_tensors(g, o, sp, cap, p) || plan_band_buffers(tp, cap, p)) goto nomem;
  for (int i = 0; i < g->num_states; i++)  /* recurrent state: one slot per pair */
    if (plan_state_pair(g, tp, elem, sp, prods, cap, i, p)) goto nomem;
  if (plan_inplace(g, tp, elem, p)) goto nomem;
  if ((st = plan_arena(g, o, p, err))) goto fail;
  goto done;
nomem:
  st = fv_fail(err, FV_ERR_NOMEM, "%s: memory plan: out of memory", g->path);
fail:
  fv_mem_plan_free(p);
done:
  free(sp), free(prods);
  return st;
}

/* ======================================================================
 * Verification
 * ====================================================================== */

static const char *tname(const fv_graph *g, int t) { return t >= 0 ? g->tensors[t].name : "?"; }

/* Legality of buffer Y taking over X's bytes (X live until Y's first step). */
static int inplace_legal(const fv_graph *g, const int *elem, const fv_tile_plan *tp, const fv_mem_plan *p, int X,
                         int Y) {
  const fv_mem_buf *x = &p->bufs[X], *y = &p->bufs[Y];
  int s = y->first;
  if (s < 0 || s >= p->num_steps || x->last != s || x->bytes != y->bytes || x->offset != y->offset ||
      x->kind != y->kind || is_output(g, x->tensor))
    return 0;
  const fv_node *n = &g->nodes[p->steps[s]];
  if (root(g, n->outputs[0]) != y->tensor) return 0;
  if (x->kind == FV_BUF_BAND && (x->chain != y->chain || !tp || !same_rows(&tp->chains[x->chain], x->tensor, y->tensor)))
    return 0;
  for (int k = 0; k < n->num_inputs; k++)
    if (root(g, n->inputs[k]) == x->tensor && fv_plan_inplace_ok(g, elem, n, k)) return 1;
  return 0;
}

#define VFAIL(...) return fv_fail(err, FV_ERR_ARG, __VA_ARGS__)

/* 1. the schedule: each live node once (pos: its step), producers first */
static fv_status verify_schedule(const fv_graph *g, const fv_mem_plan *p, const int *prods, int *pos, fv_error *err) {
  int S = p->num_steps, N = g->num_nodes;
  for (int v = 0; v < N; v++) pos[v] = -1;
  for (int s = 0; s < S; s++) {
    int v = p->steps[s];
    if (v < 0 || v >= N || g->nodes[v].dead || pos[v] >= 0) VFAIL("%s: plan verify: step %d: node %d is not a live node once", g->path, s, v);
    pos[v] = s;
  }
  for (int v = 0; v < N; v++)
    if (!g->nodes[v].dead && pos[v] < 0) VFAIL("%s: plan verify: node \"%s\" is not scheduled", g->path, g->nodes[v].name);
  for (int s = 0; s < S; s++) {
    const fv_node *n = &g->nodes[p->steps[s]];
    for (int k = 0; k < n->num_inputs; k++) {
      int x = root(g, n->inputs[k]);
      if (x < 0 || is_const(g, x)) continue;
      int pr = prods[x];
      if (pr >= 0 ? pos[pr] >= s : !is_graph_input(g, x))
        VFAIL("%s: plan verify: step %d (\"%s\") reads \"%s\" before it is produced", g->path, s, n->name, tname(g, x));
    }
  }
  return FV_OK;
}

/* 2. each buffer inside its region, aligned, big enough */
static fv_status verify_bounds(const fv_graph *g, const fv_tile_plan *tp, const fv_mem_plan *p, fv_error *err) {
  int S = p->num_steps;
  for (int b = 0; b < p->num_bufs; b++) {
    const fv_mem_buf *bf = &p->bufs[b];
    int64_t limit = bf->region == FV_REGION_ARENA ? p->arena_size : bf->region == FV_REGION_STATE ? p->state_size : bf->bytes;
    if (bf->offset < 0 || bf->offset % p->align || bf->offset + bf->bytes > limit)
      VFAIL("%s: plan verify: \"%s\" at %lld (+%lld) is misaligned or outside its region of %lld bytes", g->path,
            tname(g, bf->tensor), (long long)bf->offset, (long long)bf->bytes, (long long)limit);
    if (bf->first > bf->last || bf->first < 0 || bf->last >= (S > 0 ? S : 1))
      VFAIL("%s: plan verify: \"%s\" has live range [%d, %d]", g->path, tname(g, bf->tensor), bf->first, bf->last);
    if (bf->kind == FV_BUF_BAND) {
      const fv_tile_chain *c = bf->chain >= 0 && tp && bf->chain < tp->num_chains ? &tp->chains[bf->chain] : NULL;
      int k = c ? fv_tile_find(c, bf->tensor) : -1;
      if (k < 0) VFAIL("%s: plan verify: band buffer of \"%s\" has no chain", g->path, tname(g, bf->tensor));
      for (int bd = 0; bd < c->num_bands; bd++) {
        size_t i = (size_t)bd * c->num_tensors + k;
        if ((int64_t)(c->row1[i] - c->row0[i]) * c->tensors[k].row_bytes > bf->bytes)
          VFAIL("%s: plan verify: band %d of \"%s\" needs %d rows, the buffer holds %lld bytes", g->path, bd,
                tname(g, bf->tensor), c->row1[i] - c->row0[i], (long long)bf->bytes);
      }
    }
  }
  return FV_OK;
}

/* 3. every use covered by a live buffer; inputs live from step 0, outputs to the end */
static fv_status verify_uses(const fv_graph *g, const fv_tile_plan *tp, const fv_mem_plan *p, fv_error *err) {
  int S = p->num_steps;
  for (int s = 0; s < S; s++) {
    int v = p->steps[s];
    const fv_node *n = &g->nodes[v];
    int c = tp ? tp->node_chain[v] : -1;
    for (int k = -n->num_outputs; k < n->num_inputs; k++) {
      int t = root(g, k < 0 ? n->outputs[-k - 1] : n->inputs[k]);
      if (t < 0 || is_const(g, t)) continue;
      int kind = -1;
      if (c >= 0 && fv_tile_find(&tp->chains[c], t) >= 0) kind = tp->chains[c].tensors[fv_tile_find(&tp->chains[c], t)].kind;
      int need_band = kind == FV_TILE_BAND || kind == FV_TILE_BOTH;
      int need_whole = !need_band || (k < 0 && kind == FV_TILE_BOTH);
      if (need_band) {
        int b = p->tensor_band[t];
        if (b < 0 || p->bufs[b].chain != c || p->bufs[b].first > s || p->bufs[b].last < s)
          VFAIL("%s: plan verify: step %d (\"%s\"): no live band buffer for \"%s\"", g->path, s, n->name, tname(g, t));
      }
      if (need_whole) {
        int b = p->tensor_buf[t];
        int a = s, e = s;
        if (c >= 0) {
          e = tp->chains[c].last_step;
          if (k < 0) a = tp->chains[c].first_step;
        }
        if (b < 0) VFAIL("%s: plan verify: step %d (\"%s\"): \"%s\" has no buffer", g->path, s, n->name, tname(g, t));
        if (p->bufs[b].region != FV_REGION_STATE && (p->bufs[b].first > a || p->bufs[b].last < e))
          VFAIL("%s: plan verify: \"%s\" is live [%d, %d] but used over [%d, %d]", g->path, tname(g, t), p->bufs[b].first,
                p->bufs[b].last, a, e);
      }
    }
  }
  for (int i = 0; i < g->num_inputs; i++) {
    int t = root(g, g->inputs[i]), b = t >= 0 ? p->tensor_buf[t] : -1;
    if (b >= 0 && p->bufs[b].first != 0) VFAIL("%s: plan verify: input \"%s\" is not live from step 0", g->path, tname(g, t));
  }
  for (int i = 0; i < g->num_outputs; i++) {
    int t = root(g, g->outputs[i]), b = t >= 0 ? p->tensor_buf[t] : -1;
    if (b < 0) VFAIL("%s: plan verify: output \"%s\" has no buffer", g->path, tname(g, t));
    if (p->bufs[b].last != S - 1) VFAIL("%s: plan verify: output \"%s\" is not live to the end", g->path, tname(g, t));
  }
  return FV_OK;
}

/* State slots a and b share bytes: legal only for a pair's input and output,
 * the output written after the input's last read (or in place, or through
 * the chain's hold buffer). */
static fv_status verify_state_share(const fv_graph *g, const fv_tile_plan *tp, const fv_mem_plan *p, const int *prods,
                                    const int *pos, const fv_mem_buf *a, const fv_mem_buf *b, fv_error *err) {
  const int S = p->num_steps, *elem = p->elem_size;
  int side_a, side_b, pa = state_pair(g, a->tensor, &side_a), pb = state_pair(g, b->tensor, &side_b);
  if (pa < 0 || pa != pb || side_a == side_b)
    VFAIL("%s: plan verify: state \"%s\" and \"%s\" share bytes", g->path, tname(g, a->tensor), tname(g, b->tensor));
  int in = side_a == 0 ? a->tensor : b->tensor, out = side_a == 0 ? b->tensor : a->tensor;
  const fv_mem_buf *ob = side_a == 0 ? b : a;
  int last_read = -1, write = -1, prod = prods[out];
  for (int s = 0; s < S; s++) {
    const fv_node *n = &g->nodes[p->steps[s]];
    for (int k = 0; k < n->num_inputs; k++)
      if (root(g, n->inputs[k]) == in) last_read = s;
  }
  write = prod >= 0 ? pos[prod] : -1;
  int c = tp && prod >= 0 ? tp->node_chain[prod] : -1;
  int write_from = c >= 0 ? tp->chains[c].first_step : write;
  int ok = last_read < write_from;
  if (!ok && c < 0 && last_read == write)
    for (int k = 0; k < g->nodes[prod].num_inputs; k++)
      ok |= root(g, g->nodes[prod].inputs[k]) == in && fv_plan_inplace_ok(g, elem, &g->nodes[prod], k);
  if (!ok && c >= 0) {
    /* the hold scheme: every read inside the chain, before the write */
    const fv_tile_chain *ch = &tp->chains[c];
    int kin = fv_tile_find(ch, in), kout = fv_tile_find(ch, out);
    ok = kin >= 0 && kout >= 0 && last_read <= ch->last_step && ch->tensors[kin].height == ch->tensors[kout].height;
    for (int s = 0; ok && s < S; s++) {
      const fv_node *n = &g->nodes[p->steps[s]];
      for (int k = 0; k < n->num_inputs; k++)
        if (root(g, n->inputs[k]) == in && s >= ch->first_step && (tp->node_chain[p->steps[s]] != c || s >= write)) ok = 0;
    }
    int rows = ok ? hold_rows(ch, kin, kout) : -1;
    ok = rows == 0 || (rows > 0 && ob->hold >= 0 && p->bufs[ob->hold].kind == FV_BUF_HOLD &&
                       p->bufs[ob->hold].bytes >= (int64_t)rows * ch->tensors[kout].row_bytes &&
                       p->bufs[ob->hold].first <= ch->first_step && p->bufs[ob->hold].last >= ch->last_step);
  }
  if (!ok)
    VFAIL("%s: plan verify: state output \"%s\" overwrites \"%s\" while it is still read", g->path, tname(g, out),
          tname(g, in));
  return FV_OK;
}

/* 4. no shared bytes while both live, but for legal in-place pairs */
static fv_status verify_overlaps(const fv_graph *g, const fv_tile_plan *tp, const fv_mem_plan *p, const int *prods,
                                 const int *pos, fv_error *err) {
  const int *elem = p->elem_size;
  for (int i = 0; i < p->num_bufs; i++) {
    const fv_mem_buf *a = &p->bufs[i];
    if (a->region == FV_REGION_IO) continue;
    for (int j = i + 1; j < p->num_bufs; j++) {
      const fv_mem_buf *b = &p->bufs[j];
      if (b->region != a->region || a->bytes == 0 || b->bytes == 0) continue;
      if (a->offset >= b->offset + b->bytes || b->offset >= a->offset + a->bytes) continue;
      if (a->region == FV_REGION_ARENA) {
        if (!overlaps(a->first, a->last, b->first, b->last)) continue;
        int ok = (b->inplace_of == i && inplace_legal(g, elem, tp, p, i, j)) ||
                 (a->inplace_of == j && inplace_legal(g, elem, tp, p, j, i));
        if (!ok)
          VFAIL("%s: plan verify: \"%s\" [%d, %d] and \"%s\" [%d, %d] share bytes", g->path, tname(g, a->tensor), a->first,
                a->last, tname(g, b->tensor), b->first, b->last);
        continue;
      }
      /* state slots persist across frames: only a pair's input and output share */
      fv_status st = verify_state_share(g, tp, p, prods, pos, a, b, err);
      if (st) return st;
    }
  }
  return FV_OK;
}

/* 5. state pairs: the output in the slot, or copied there at the end */
static fv_status verify_state_slots(const fv_graph *g, const fv_mem_plan *p, fv_error *err) {
  for (int i = 0; i < g->num_states; i++) {
    int in = root(g, g->states[i].input), out = root(g, g->states[i].output);
    int bi = in >= 0 ? p->tensor_buf[in] : -1, bo = out >= 0 ? p->tensor_buf[out] : -1;
    if (in == out) continue;
    if (bi < 0 || bo < 0 || p->bufs[bi].region != FV_REGION_STATE)
      VFAIL("%s: plan verify: state \"%s\" has no slot", g->path, tname(g, in));
    const fv_mem_buf *ob = &p->bufs[bo];
    if (ob->region == FV_REGION_STATE ? ob->offset != p->bufs[bi].offset : !ob->state_copy || ob->last != p->num_steps - 1)
      VFAIL("%s: plan verify: state output \"%s\" neither goes into its slot nor is copied there", g->path, tname(g, out));
  }
  return FV_OK;
}

fv_status fv_mem_plan_verify(const fv_graph *g, const fv_tile_plan *tp, const fv_mem_plan *p, fv_error *err) {
  fv_status st = FV_OK;
  const int *elem = p->elem_size;
  int *pos = malloc(((size_t)g->num_nodes + 1) * sizeof *pos), *prods = malloc(((size_t)g->num_tensors + 1) * sizeof *prods);
  if (!pos || !prods || !elem) {
    free(pos), free(prods);
    return fv_fail(err, FV_ERR_NOMEM, "verify: out of memory or an empty plan");
  }
  if (live_producers(g, prods)) st = fv_fail(err, FV_ERR_ARG, "%s: plan verify: two live nodes write one tensor", g->path);
  else if (!!tp != !!p->tiled)
    st = fv_fail(err, FV_ERR_ARG, "%s: plan verify: the plan was %s a tile plan", g->path, p->tiled ? "built with" : "built without");
  for (int b = 0; !st && b < p->num_bufs; b++)
    if (p->bufs[b].kind == FV_BUF_TENSOR && p->bufs[b].bytes != tensor_bytes(g, elem, p->bufs[b].tensor))
      st = fv_fail(err, FV_ERR_ARG, "%s: plan verify: \"%s\" has %lld bytes, it holds %lld", g->path, tname(g, p->bufs[b].tensor),
                   (long long)p->bufs[b].bytes, (long long)tensor_bytes(g, elem, p->bufs[b].tensor));
  if (!st) st = verify_schedule(g, p, prods, pos, err);
  if (!st) st = verify_bounds(g, tp, p, err);
  if (!st) st = verify_uses(g, tp, p, err);
  if (!st) st = verify_overlaps(g, tp, p, prods, pos, err);
  if (!st) st = verify_state_slots(g, p, err);
  free(pos), free(prods);
  return st;
}
#undef VFAIL

/* ======================================================================
 * The whole model
 * ====================================================================== */

void fv_model_plan_free(fv_model_plan *mp) {
  free(mp->elem_size);
  fv_tile_plan_free(&mp->tiles);
  fv_mem_plan_free(&mp->untiled);
  fv_mem_plan_free(&mp->tiled);
  free(mp->chain_peak_untiled), free(mp->chain_peak_tiled);
  memset(mp, 0, sizeof *mp);
}

/* The tile plan for opts *to, less the chains that cost more than they save;
 * *cost: its arena + state with the greedy orders (the judge of both). */
static fv_status plan_tiles(const fv_graph *g, const fv_plan_config *c, const fv_tile_opts *to, const fv_mem_opts *mo,
                            fv_tile_plan *tp, int64_t *cost, fv_error *err) {
  *cost = -1;
  fv_status st = fv_tile_plan_build(g, to, tp, err);
  if (st) return st;
  /* a chain keeps every whole tensor it reads or writes live over its whole
   * span; where that costs more than its band buffers save, drop it */
  fv_mem_opts quick = *mo;
  quick.order = tp->steps, quick.num_order = tp->num_steps;
  quick.tiles = tp;
  quick.strategies = (1u << FV_STRATEGY_SEARCH) - 1;
  fv_mem_plan trial;
  if (!(st = fv_mem_plan_build(g, &quick, &trial, err))) {
    *cost = trial.arena_size + trial.state_size;
    fv_mem_plan_free(&trial);
  }
  for (int i = 0; !st && i < tp->num_chains && c->band_rows <= 0;) {
    fv_tile_plan without;
    if ((st = fv_tile_plan_copy(&without, tp, g->num_nodes, err))) break;
    fv_tile_plan_drop_chain(&without, i);
    quick.tiles = &without;
    int64_t c2 = -1;
    if (!(st = fv_mem_plan_build(g, &quick, &trial, err))) {
      c2 = trial.arena_size + trial.state_size;
      fv_mem_plan_free(&trial);
    }
    fv_tile_plan_free(&without);
    quick.tiles = tp;
    if (!st && c2 < *cost) {
      fv_tile_plan_drop_chain(tp, i);
      *cost = c2;
    } else {
      i++;
    }
  }
  if (st) fv_tile_plan_free(tp);
  return st;
}

fv_status fv_plan_model(const fv_graph *g, const fv_plan_config *c, fv_model_plan *mp, fv_error *err) {
  memset(mp, 0, sizeof *mp);
  if (c->act_bytes != 1 && c->act_bytes != 2 && c->act_bytes != 4 && !c->elem_size)
    return fv_fail(err, FV_ERR_ARG, "plan: %d bytes per activation (1, 2 or 4)", c->act_bytes);
  mp->elem_size = malloc(((size_t)g->num_tensors + 1) * sizeof *mp->elem_size);
  if (!mp->elem_size) return fv_fail(err, FV_ERR_NOMEM, "plan: out of memory");
  if (c->elem_size) memcpy(mp->elem_size, c->elem_size, (size_t)g->num_tensors * sizeof *mp->elem_size);
  else fv_plan_elem_sizes(g, c->act_bytes, mp->elem_size);
  fv_tile_opts to = {.elem_size = mp->elem_size, .board = c->board, .band_rows = c->band_rows,
                     .max_recompute = c->max_recompute, .no_chains = c->board == NULL, .can_band = c->can_band};
  fv_mem_opts mo = {.elem_size = mp->elem_size, .io_caller = c->io_caller, .search = c->search};
  /* how many pooling / upsampling levels a chain may span: fusing across one
   * doubles the halo above it, so spanning every level can leave a U-Net with
   * two bands; each limit judged with the greedy orders, the first cheapest
   * kept (forced bands: any span) */
  static const int spans[] = {1, 2, 3, 4, 5, 0};
  const int num_spans = c->band_rows > 0 || !c->board ? 1 : (int)(sizeof spans / sizeof spans[0]);
  fv_status st = FV_OK;
  int64_t cost = -1;
  for (int i = 0; !st && i < num_spans; i++) {
    fv_tile_plan tp;
    int64_t c2;
    to.span = num_spans == 1 ? 0 : spans[i];
    if ((st = plan_tiles(g, c, &to, &mo, &tp, &c2, err))) break;
    if (i == 0 || c2 < cost) {
      if (i > 0) fv_tile_plan_free(&mp->tiles);
      mp->tiles = tp, cost = c2;
    } else {
      fv_tile_plan_free(&tp);
    }
  }
  mo.order = mp->tiles.steps, mo.num_order = mp->tiles.num_steps;
  if (!st) st = fv_mem_plan_build(g, &mo, &mp->untiled, err);
  /* the schedule is the same: with no chains the tiled plan is the untiled one */
  if (!st && cost > mp->untiled.arena_size + mp->untiled.state_size && c->band_rows <= 0)
    while (mp->tiles.num_chains > 0) fv_tile_plan_drop_chain(&mp->tiles, 0);
  mo.tiles = &mp->tiles;
  if (!st) st = fv_mem_plan_build(g, &mo, &mp->tiled, err);
  /* judged again with every strategy: tiling that saves no memory is dropped (on
   * this host it did not pay for its recompute in time either: docs/memory-planning.md) */
  if (!st && mp->tiles.num_chains > 0 && c->band_rows <= 0 &&
      mp->tiled.arena_size + mp->tiled.state_size >= mp->untiled.arena_size + mp->untiled.state_size) {
    while (mp->tiles.num_chains > 0) fv_tile_plan_drop_chain(&mp->tiles, 0);
    fv_mem_plan_free(&mp->tiled);
    st = fv_mem_plan_build(g, &mo, &mp->tiled, err);
  }
  if (!st) st = fv_mem_plan_verify(g, NULL, &mp->untiled, err);
  if (!st) st = fv_mem_plan_verify(g, &mp->tiles, &mp->tiled, err);
  if (!st) {
    size_t n = (size_t)mp->tiles.num_chains + 1;
    mp->chain_peak_untiled = calloc(n, sizeof *mp->chain_peak_untiled);
    mp->chain_peak_tiled = calloc(n, sizeof *mp->chain_peak_tiled);
    if (!mp->chain_peak_untiled || !mp->chain_peak_tiled) st = fv_fail(err, FV_ERR_NOMEM, "plan: out of memory");
  }
  for (int i = 0; !st && i < mp->tiles.num_chains; i++) {
    const fv_tile_chain *ch = &mp->tiles.chains[i];
    for (int s = ch->first_step; s <= ch->last_step; s++) {
      if (mp->untiled.live[s] > mp->chain_peak_untiled[i]) mp->chain_peak_untiled[i] = mp->untiled.live[s];
      if (mp->tiled.live[s] > mp->chain_peak_tiled[i]) mp->chain_peak_tiled[i] = mp->tiled.live[s];
    }
  }
  if (st) fv_model_plan_free(mp);
  return st;
}
