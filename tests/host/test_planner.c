/* codegen/planner.c and codegen/tiling.c against checkers written here from
 * the graph alone: liveness, the kinds of chain tensors, the rows each band
 * needs (from kernel sizes, strides, pads), in-place legality and the state
 * hold scheme are recomputed independently and every plan is checked pair by
 * pair at every step (brute force), on random interval sets, small synthetic
 * graphs and the zoo models at 128x128 and 1280x720. */
#include <limits.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include <cmocka.h>

#include "../../codegen/boards.h"
#include "../../codegen/lower_s8.h"
#include "../../codegen/planner.h"
#include "../../codegen/tiling.h"

/* ---- small utilities ----------------------------------------------------- */

/* xorshift64*: the same sequence everywhere. */
static uint64_t rng_state = 0x9E3779B97F4A7C15ull;
static uint64_t rng_u64(void) {
  rng_state ^= rng_state >> 12;
  rng_state ^= rng_state << 25;
  rng_state ^= rng_state >> 27;
  return rng_state * 2685821657736338717ull;
}
static int rng_int(int lo, int hi) { return lo + (int)((rng_u64() >> 33) % (uint64_t)(hi - lo + 1)); }

static int problems, quiet;
static void problem(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
static void problem(const char *fmt, ...) {
  if (problems++ < 12 && !quiet) {
    va_list ap;
    va_start(ap, fmt);
    fputs("  problem: ", stderr);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
  }
}

static int64_t up(int64_t v, int64_t a) { return (v + a - 1) / a * a; }

/* ---- random interval sets: brute force ------------------------------------ */

/* Every pair of items live at the same step must have disjoint bytes; offsets
 * aligned; all inside the arena; the arena at least the most live bytes. */
static void check_items(const fv_arena_item *it, int n, int64_t align, int64_t arena) {
  int lo = INT_MAX, hi = INT_MIN;
  for (int i = 0; i < n; i++) {
    if (it[i].first < lo) lo = it[i].first;
    if (it[i].last > hi) hi = it[i].last;
    if (it[i].offset < 0 || it[i].offset % align) problem("item %d at %lld is not aligned to %lld", i, (long long)it[i].offset, (long long)align);
    if (it[i].offset + it[i].size > arena) problem("item %d ends at %lld past the arena %lld", i, (long long)(it[i].offset + it[i].size), (long long)arena);
  }
  int64_t most = 0;
  for (int s = lo; s <= hi; s++) {
    int64_t live = 0;
    for (int i = 0; i < n; i++) {
      if (it[i].first > s || s > it[i].last) continue;
      live += up(it[i].size, align);
      for (int j = i + 1; j < n; j++) {
        if (it[j].first > s || s > it[j].last || !it[i].size || !it[j].size) continue;
        if (it[i].offset < it[j].offset + it[j].size && it[j].offset < it[i].offset + it[i].size)
          problem("step %d: items %d and %d overlap", s, i, j);
      }
    }
    if (live > most) most = live;
  }
  if (arena < most) problem("arena %lld below the %lld bytes live at once", (long long)arena, (long long)most);
}

static void random_items(fv_arena_item *it, int n, int steps) {
  for (int i = 0; i < n; i++) {
    int a = rng_int(0, steps - 1), b = rng_int(0, steps - 1);
    it[i].first = a < b ? a : b;
    it[i].last = a < b ? b : a;
    if (rng_int(0, 3) == 0) it[i].last = it[i].first; /* short-lived temporaries */
    int kind = rng_int(0, 9);
    it[i].size = kind == 0 ? 0 : kind < 6 ? rng_int(1, 5000) : (int64_t)rng_int(1, 4000) * rng_int(100, 3000);
    it[i].offset = -1;
  }
}

static void test_random_intervals(void **state) {
  (void)state;
  static const int64_t aligns[] = {1, 16, 64, 128};
  int improved = 0;
  for (int round = 0; round < 300; round++) {
    int n = rng_int(1, 70), steps = rng_int(1, 45);
    int64_t align = aligns[round % 4];
    fv_arena_item *it = calloc((size_t)n, sizeof *it), *copy = calloc((size_t)n, sizeof *copy);
    assert_non_null(it);
    assert_non_null(copy);
    random_items(it, n, steps);
    fv_arena_result all, one;
    fv_error err = {0};
    int64_t each[FV_STRATEGY_COUNT];
    /* every strategy on its own */
    for (int s = 0; s < FV_STRATEGY_COUNT; s++) {
      memcpy(copy, it, (size_t)n * sizeof *it);
      fv_search_opts so = {.seed = (uint64_t)round + 1, .max_evals = 400};
      assert_int_equal(fv_arena_plan(copy, n, align, 1u << s, &so, &one, &err), FV_OK);
      each[s] = one.size[s];
      problems = 0;
      check_items(copy, n, align, each[s]);
      if (problems) fail_msg("round %d strategy %s: %d problems", round, fv_strategy_name((fv_strategy)s), problems);
    }
    /* all of them: the best of each, never worse than greedy-by-size */
    memcpy(copy, it, (size_t)n * sizeof *it);
    fv_search_opts so = {.seed = 7, .max_evals = 600};
    assert_int_equal(fv_arena_plan(copy, n, align, 0, &so, &all, &err), FV_OK);
    int64_t best = all.size[all.best];
    problems = 0;
    check_items(copy, n, align, best);
    if (problems) fail_msg("round %d best: %d problems", round, problems);
    assert_true(best <= all.size[FV_STRATEGY_GREEDY_SIZE]);
    for (int s = 0; s < FV_STRATEGY_SEARCH; s++) assert_true(best <= each[s]);
    assert_true(best >= all.lower_bound);
    if (best < all.size[FV_STRATEGY_GREEDY_SIZE]) improved++;
    /* reproducible: the same seed places the same way */
    fv_arena_result again;
    assert_int_equal(fv_arena_plan(it, n, align, 0, &so, &again, &err), FV_OK);
    assert_int_equal(again.size[again.best], best);
    for (int i = 0; i < n; i++) assert_int_equal(it[i].offset, copy[i].offset);
    free(it);
    free(copy);
  }
  /* greedy-by-size is not optimal on such sets; the other orders and the
   * search must find better placements on some of them */
  print_message("search or another order beat greedy-by-size on %d of 300 sets\n", improved);
  assert_true(improved > 10);
}

/* A set where every greedy order misses the lower bound and only the search
 * reaches it (found by a random search over small sets). */
static void test_search_beats_greedy(void **state) {
  (void)state;
  fv_arena_item it[] = {{2, 3, 1, 0}, {0, 2, 4, 0}, {3, 4, 6, 0}, {0, 4, 4, 0}, {1, 1, 5, 0}};
  fv_arena_result r;
  fv_error err = {0};
  fv_search_opts so = {.seed = 1, .max_evals = 500};
  assert_int_equal(fv_arena_plan(it, 5, 1, 0, &so, &r, &err), FV_OK);
  problems = 0;
  check_items(it, 5, 1, r.size[r.best]);
  assert_int_equal(problems, 0);
  assert_int_equal(r.lower_bound, 13);
  for (int s = 0; s < FV_STRATEGY_SEARCH; s++) assert_true(r.size[s] > 13);
  assert_int_equal(r.best, FV_STRATEGY_SEARCH);
  assert_int_equal(r.size[r.best], 13);
}

static void test_search_bounded(void **state) {
  (void)state;
  int n = 400;
  fv_arena_item *it = calloc((size_t)n, sizeof *it);
  assert_non_null(it);
  random_items(it, n, 120);
  fv_arena_result r, again;
  fv_error err = {0};
  fv_search_opts so = {.seed = 11, .max_evals = 1000000, .max_work = 100 * 400};
  assert_int_equal(fv_arena_plan(it, n, 64, 0, &so, &r, &err), FV_OK);
  print_message("400 items: %d placements\n", r.evals);
  assert_true(r.evals <= 100 + 1);  /* the work cap, whatever the clock says; a restart may add one */
  problems = 0;
  check_items(it, n, 64, r.size[r.best]);
  assert_int_equal(problems, 0);
  /* no clock: the same inputs give the same plan */
  assert_int_equal(fv_arena_plan(it, n, 64, 0, &so, &again, &err), FV_OK);
  assert_int_equal(again.size[again.best], r.size[r.best]);
  free(it);
}

/* ---- graph plans: the independent checker --------------------------------- */

static int tensor_root(const fv_graph *g, int t) { return t < 0 ? -1 : fv_graph_storage(g, t); }
static int is_const_t(const fv_graph *g, int t) { return g->tensors[t].data != NULL; }

static int is_in_list(const int *list, int n, int t, const fv_graph *g) {
  for (int i = 0; i < n; i++)
    if (tensor_root(g, list[i]) == t) return 1;
  return 0;
}

static int state_side(const fv_graph *g, int t, int *pair) {
  for (int i = 0; i < g->num_states; i++) {
    if (tensor_root(g, g->states[i].input) == t) { *pair = i; return 0; }
    if (tensor_root(g, g->states[i].output) == t) { *pair = i; return 1; }
  }
  *pair = -1;
  return -1;
}

/* The ops whose element i depends only on element i of their inputs, from
 * the operator definitions (not the planner's list). */
static int test_elementwise(const fv_node *n) {
  switch (n->op) {
  case FV_OP_RELU: case FV_OP_LEAKY_RELU: case FV_OP_ELU: case FV_OP_TANH: case FV_OP_SIGMOID:
  case FV_OP_CLIP: case FV_OP_LOG: case FV_OP_EXP: case FV_OP_ABS: case FV_OP_SQRT: case FV_OP_NEG:
  case FV_OP_FLOOR: case FV_OP_IDENTITY: case FV_OP_POW: case FV_OP_ADD: case FV_OP_SUB: case FV_OP_MUL:
  case FV_OP_DIV: case FV_OP_MAX: case FV_OP_MIN: return 1;
  default: return 0;
  }
}

static int64_t height(const fv_graph *g, int t) {
  int64_t d[4];
  fv_tensor_dims4(&g->tensors[t], d);
  return d[2];
}

typedef struct iv { int a, b; } iv;  /* [a, b], a > b when empty */
static void iv_add(iv *v, int a, int b) {
  if (v->a > v->b) v->a = a, v->b = b;
  else {
    if (a < v->a) v->a = a;
    if (b > v->b) v->b = b;
  }
}

typedef struct gctx {
  const fv_graph *g;
  const fv_tile_plan *tp;
  const fv_mem_plan *p;
  int S, *pos, *prod, *chain, *c0, *c1;
  iv *whole, *band;  /* required live steps per tensor */
} gctx;

/* The tile plan's kind for t in chain c, or -1. */
static int plan_kind(const fv_tile_plan *tp, int c, int t) {
  if (!tp || c < 0) return -1;
  int k = fv_tile_find(&tp->chains[c], t);
  return k < 0 ? -1 : (int)tp->chains[c].tensors[k].kind;
}

/* The kind of t in chain c from the graph: produced in the chain and read
 * only there is a band; read outside or a graph output too keeps the whole
 * tensor. */
static int expected_kind(const gctx *x, int c, int t) {
  const fv_graph *g = x->g;
  int p = x->prod[t];
  if (p < 0 || x->chain[p] != c) return FV_TILE_FULL_IN;
  int inside = 0, outside = is_in_list(g->outputs, g->num_outputs, t, g);
  for (int v = 0; v < g->num_nodes; v++) {
    if (g->nodes[v].dead) continue;
    for (int k = 0; k < g->nodes[v].num_inputs; k++)
      if (tensor_root(g, g->nodes[v].inputs[k]) == t) {
        if (x->chain[v] == c) inside = 1;
        else outside = 1;
      }
  }
  return inside && outside ? FV_TILE_BOTH : inside ? FV_TILE_BAND : FV_TILE_FULL_OUT;
}

static void band_rows_of(const fv_tile_chain *c, int b, int t, int *r0, int *r1) {
  int k = fv_tile_find(c, t);
  assert_true(k >= 0);
  *r0 = c->row0[(size_t)b * c->num_tensors + k];
  *r1 = c->row1[(size_t)b * c->num_tensors + k];
}

static void share(int64_t h, int n, int b, int *r0, int *r1) {
  *r0 = (int)(b * h / n);
  *r1 = (int)((b + 1) * h / n);
}

/* Whether buffer Y legally takes over X's bytes at step s (the test's rule). */
static int legal_inplace(const gctx *x, int X, int Y, int s) {
  const fv_graph *g = x->g;
  const fv_mem_buf *bx = &x->p->bufs[X], *by = &x->p->bufs[Y];
  if (by->inplace_of != X) return 0;
  const fv_node *n = &g->nodes[x->p->steps[s]];
  if (!test_elementwise(n) || tensor_root(g, n->outputs[0]) != by->tensor) return 0;
  if (x->prod[by->tensor] != x->p->steps[s]) return 0;
  const iv *rx = bx->kind == FV_BUF_BAND ? &x->band[bx->tensor] : &x->whole[bx->tensor];
  if (rx->b != s || bx->bytes != by->bytes || bx->kind != by->kind) return 0;
  if (is_in_list(g->outputs, g->num_outputs, bx->tensor, g)) return 0;
  if (fv_tensor_count(&g->tensors[bx->tensor]) != fv_tensor_count(&g->tensors[by->tensor])) return 0;
  int reads = 0;
  for (int k = 0; k < n->num_inputs; k++) reads |= tensor_root(g, n->inputs[k]) == bx->tensor;
  if (!reads) return 0;
  if (bx->kind == FV_BUF_BAND) {
    const fv_tile_chain *c = &x->tp->chains[bx->chain];
    if (by->chain != bx->chain) return 0;
    for (int b = 0; b < c->num_bands; b++) {
      int a0, a1, b0, b1;
      band_rows_of(c, b, bx->tensor, &a0, &a1);
      band_rows_of(c, b, by->tensor, &b0, &b1);
      if (a0 != b0 || a1 != b1) return 0;
    }
  }
  return 1;
}

/* The state hold scheme, simulated band by band: no band reads a row of the
 * state input after an earlier band overwrote it; rows still needed are held
 * (at most `hold` rows) and committed when the next band writes. */
static int simulate_hold(const gctx *x, int c, int in, int out, int hold) {
  const fv_tile_chain *ch = &x->tp->chains[c];
  int H = (int)height(x->g, in), N = ch->num_bands;
  if (height(x->g, out) != H) return 0;
  char *over = calloc((size_t)H + 1, 1), *held = calloc((size_t)H + 1, 1);
  assert_non_null(over);
  assert_non_null(held);
  int ok = 1;
  for (int b = 0; b < N && ok; b++) {
    int r0, r1;
    band_rows_of(ch, b, in, &r0, &r1);
    for (int r = r0; r < r1; r++)
      if (over[r]) ok = 0;
    for (int r = 0; r < H; r++)
      if (held[r]) over[r] = 1, held[r] = 0;
    int p0, p1, count = 0;
    share(H, N, b, &p0, &p1);
    for (int r = p0; r < p1; r++) {
      int later = 0;
      for (int j = b + 1; j < N; j++) {
        int q0, q1;
        band_rows_of(ch, j, in, &q0, &q1);
        later |= q0 <= r && r < q1;
      }
      if (later) held[r] = 1, count++;
      else over[r] = 1;
    }
    if (count > hold) ok = 0;
  }
  free(over);
  free(held);
  return ok;
}

static void check_plan(const fv_graph *g, const fv_tile_plan *tp, const fv_mem_plan *p, int io_caller) {
  gctx x = {g, tp, p, p->num_steps, NULL, NULL, NULL, NULL, NULL, NULL, NULL};
  int N = g->num_nodes, T = g->num_tensors, S = p->num_steps;
  x.pos = malloc((size_t)N * sizeof *x.pos), x.chain = malloc((size_t)N * sizeof *x.chain);
  x.prod = malloc((size_t)T * sizeof *x.prod);
  int nc = tp ? tp->num_chains : 0;
  x.c0 = malloc(((size_t)nc + 1) * sizeof *x.c0), x.c1 = malloc(((size_t)nc + 1) * sizeof *x.c1);
  x.whole = malloc((size_t)T * sizeof *x.whole), x.band = malloc((size_t)T * sizeof *x.band);
  assert_true(x.pos && x.chain && x.prod && x.c0 && x.c1 && x.whole && x.band);
  /* producers among live nodes, positions, the schedule is topological */
  for (int t = 0; t < T; t++) x.prod[t] = -1, x.whole[t] = x.band[t] = (iv){1, 0};
  for (int v = 0; v < N; v++) {
    x.pos[v] = -1;
    x.chain[v] = tp ? tp->node_chain[v] : -1;
    for (int o = 0; !g->nodes[v].dead && o < g->nodes[v].num_outputs; o++)
      if (g->nodes[v].outputs[o] >= 0) x.prod[tensor_root(g, g->nodes[v].outputs[o])] = v;
  }
  for (int s = 0; s < S; s++) {
    int v = p->steps[s];
    if (v < 0 || v >= N || g->nodes[v].dead || x.pos[v] >= 0) problem("step %d: node %d", s, v);
    else x.pos[v] = s;
  }
  for (int v = 0; v < N; v++)
    if (!g->nodes[v].dead && x.pos[v] < 0) problem("node %s not scheduled", g->nodes[v].name);
  if (problems) goto out;
  for (int s = 0; s < S; s++) {
    const fv_node *n = &g->nodes[p->steps[s]];
    for (int k = 0; k < n->num_inputs; k++) {
      int t = tensor_root(g, n->inputs[k]);
      if (t >= 0 && !is_const_t(g, t) && x.prod[t] >= 0 && x.pos[x.prod[t]] >= s)
        problem("step %d reads %s before its producer", s, g->tensors[t].name);
    }
  }
  /* chains: contiguous, their tensors of the kinds the graph implies */
  for (int c = 0; c < nc; c++) {
    x.c0[c] = INT_MAX, x.c1[c] = -1;
    int members = 0;
    for (int v = 0; v < N; v++)
      if (x.chain[v] == c) {
        members++;
        if (x.pos[v] < x.c0[c]) x.c0[c] = x.pos[v];
        if (x.pos[v] > x.c1[c]) x.c1[c] = x.pos[v];
      }
    if (members < 2 || x.c1[c] - x.c0[c] + 1 != members) problem("chain %d is not contiguous", c);
    if (tp->chains[c].first_step != x.c0[c] || tp->chains[c].last_step != x.c1[c]) problem("chain %d span", c);
    for (int v = 0; v < N; v++) {
      if (x.chain[v] != c) continue;
      const fv_node *n = &g->nodes[v];
      for (int k = -1; k < n->num_inputs; k++) {
        int t = tensor_root(g, k < 0 ? n->outputs[0] : n->inputs[k]);
        if (t < 0 || is_const_t(g, t)) continue;
        int want = expected_kind(&x, c, t), got = plan_kind(tp, c, t);
        if (want != got) problem("chain %d: %s is kind %d, the graph says %d", c, g->tensors[t].name, got, want);
      }
    }
  }
  /* required lives, from the uses */
  for (int s = 0; s < S; s++) {
    int v = p->steps[s], c = x.chain[v];
    const fv_node *n = &g->nodes[v];
    for (int o = 0; o < n->num_outputs; o++) {
      int t = tensor_root(g, n->outputs[o]);
      if (t < 0 || is_const_t(g, t)) continue;
      int kind = plan_kind(tp, c, t);
      if (c < 0) iv_add(&x.whole[t], s, s);
      else {
        if (kind == FV_TILE_BAND || kind == FV_TILE_BOTH) iv_add(&x.band[t], s, s);
        if (kind != FV_TILE_BAND) iv_add(&x.whole[t], x.c0[c], x.c1[c]);
      }
    }
    for (int k = 0; k < n->num_inputs; k++) {
      int t = tensor_root(g, n->inputs[k]);
      if (t < 0 || is_const_t(g, t)) continue;
      int kind = plan_kind(tp, c, t);
      if (c < 0) iv_add(&x.whole[t], s, s);
      else if ((kind == FV_TILE_BAND || kind == FV_TILE_BOTH) && x.prod[t] >= 0 && x.chain[x.prod[t]] == c) iv_add(&x.band[t], s, s);
      else iv_add(&x.whole[t], s, x.c1[c]);
    }
  }
  for (int i = 0; i < g->num_inputs; i++) {
    int t = tensor_root(g, g->inputs[i]);
    if (x.whole[t].a <= x.whole[t].b) x.whole[t].a = 0;
  }
  for (int i = 0; i < g->num_outputs; i++) {
    int t = tensor_root(g, g->outputs[i]);
    if (x.whole[t].a <= x.whole[t].b) x.whole[t].b = S - 1;
  }
  /* each requirement has a buffer whose claimed life covers it, in the right region */
  for (int t = 0; t < T; t++) {
    int pair, side = state_side(g, t, &pair);
    if (x.whole[t].a <= x.whole[t].b) {
      int b = p->tensor_buf[t];
      if (b < 0) { problem("%s has no buffer", g->tensors[t].name); continue; }
      const fv_mem_buf *bf = &p->bufs[b];
      if (bf->kind != FV_BUF_TENSOR || bf->tensor != t) problem("%s: wrong buffer", g->tensors[t].name);
      if (bf->bytes != fv_tensor_count(&g->tensors[t]) * p->elem_size[t]) problem("%s: %lld bytes", g->tensors[t].name, (long long)bf->bytes);
      fv_region want = side == 0 ? FV_REGION_STATE
                       : side == 1 ? (bf->state_copy ? FV_REGION_ARENA : FV_REGION_STATE)
                       : io_caller && (is_in_list(g->inputs, g->num_inputs, t, g) || is_in_list(g->outputs, g->num_outputs, t, g))
                           ? FV_REGION_IO : FV_REGION_ARENA;
      if (bf->region != want) problem("%s in region %d, expected %d", g->tensors[t].name, bf->region, want);
      if (bf->state_copy) {
        if (side != 1) problem("%s copied into a state slot but is not a state output", g->tensors[t].name);
        x.whole[t].b = S - 1;  /* copied after the last step */
      }
      if (bf->region != FV_REGION_STATE && (bf->first > x.whole[t].a || bf->last < x.whole[t].b))
        problem("%s claims life %d-%d, used %d-%d", g->tensors[t].name, bf->first, bf->last, x.whole[t].a, x.whole[t].b);
    }
    if (x.band[t].a <= x.band[t].b) {
      int b = p->tensor_band[t];
      if (b < 0) { problem("%s has no band buffer", g->tensors[t].name); continue; }
      const fv_mem_buf *bf = &p->bufs[b];
      if (bf->kind != FV_BUF_BAND || bf->region != FV_REGION_ARENA || bf->first > x.band[t].a || bf->last < x.band[t].b)
        problem("%s band buffer claims %d-%d, used %d-%d", g->tensors[t].name, bf->first, bf->last, x.band[t].a, x.band[t].b);
      const fv_tile_chain *ch = &tp->chains[bf->chain];
      int k = fv_tile_find(ch, t);
      for (int bd = 0; k >= 0 && bd < ch->num_bands; bd++) {
        int r0, r1;
        band_rows_of(ch, bd, t, &r0, &r1);
        if ((int64_t)(r1 - r0) * ch->tensors[k].row_bytes > bf->bytes) problem("%s band %d does not fit its buffer", g->tensors[t].name, bd);
      }
    }
  }
  /* offsets aligned, inside their regions */
  for (int b = 0; b < p->num_bufs; b++) {
    const fv_mem_buf *bf = &p->bufs[b];
    int64_t limit = bf->region == FV_REGION_ARENA ? p->arena_size : bf->region == FV_REGION_STATE ? p->state_size : bf->bytes;
    if (bf->offset % p->align || bf->offset < 0 || bf->offset + bf->bytes > limit)
      problem("%s at %lld+%lld outside or misaligned", g->tensors[bf->tensor].name, (long long)bf->offset, (long long)bf->bytes);
    if (bf->kind == FV_BUF_HOLD) {
      int c = bf->chain;
      if (c < 0 || c >= nc || bf->first > x.c0[c] || bf->last < x.c1[c]) problem("hold buffer of %s does not cover its chain", g->tensors[bf->tensor].name);
    }
  }
  /* brute force: at every step, every pair of arena buffers live then */
  int64_t need = 0;
  for (int s = 0; s < S; s++) {
    int64_t live = 0;
    for (int i = 0; i < p->num_bufs; i++) {
      const fv_mem_buf *a = &p->bufs[i];
      const iv *ra = a->kind == FV_BUF_BAND ? &x.band[a->tensor] : a->kind == FV_BUF_TENSOR ? &x.whole[a->tensor] : NULL;
      int la = ra ? ra->a <= s && s <= ra->b : a->first <= s && s <= a->last;
      if (a->region != FV_REGION_ARENA || !la || !a->bytes) continue;
      live += up(a->bytes, p->align);
      for (int j = i + 1; j < p->num_bufs; j++) {
        const fv_mem_buf *b = &p->bufs[j];
        const iv *rb = b->kind == FV_BUF_BAND ? &x.band[b->tensor] : b->kind == FV_BUF_TENSOR ? &x.whole[b->tensor] : NULL;
        int lb = rb ? rb->a <= s && s <= rb->b : b->first <= s && s <= b->last;
        if (b->region != FV_REGION_ARENA || !lb || !b->bytes) continue;
        if (a->offset >= b->offset + b->bytes || b->offset >= a->offset + a->bytes) continue;
        if (legal_inplace(&x, i, j, s) || legal_inplace(&x, j, i, s)) {
          live -= up(a->bytes, p->align);  /* one buffer's bytes, counted once */
          continue;
        }
        problem("step %d: %s (%s) and %s (%s) share bytes", s, g->tensors[a->tensor].name,
                a->kind == FV_BUF_BAND ? "band" : "whole", g->tensors[b->tensor].name, b->kind == FV_BUF_BAND ? "band" : "whole");
      }
    }
    if (live > need) need = live;
  }
  if (p->arena_size < need) problem("arena %lld below %lld live at once", (long long)p->arena_size, (long long)need);
  if (p->lower_bound > p->arena_size) problem("lower bound above the arena");
  if (p->result.size[p->result.best] > p->result.size[FV_STRATEGY_GREEDY_SIZE]) problem("best worse than greedy-by-size");
  /* state slots: disjoint across pairs; a pair shares only when legal */
  for (int i = 0; i < p->num_bufs; i++) {
    const fv_mem_buf *a = &p->bufs[i];
    if (a->region != FV_REGION_STATE) continue;
    for (int j = i + 1; j < p->num_bufs; j++) {
      const fv_mem_buf *b = &p->bufs[j];
      if (b->region != FV_REGION_STATE || a->offset >= b->offset + b->bytes || b->offset >= a->offset + a->bytes) continue;
      int pa, pb, sa = state_side(g, a->tensor, &pa), sb = state_side(g, b->tensor, &pb);
      if (pa < 0 || pa != pb || sa == sb) { problem("state %s and %s share bytes", g->tensors[a->tensor].name, g->tensors[b->tensor].name); continue; }
      int in = sa == 0 ? a->tensor : b->tensor, out = sa == 0 ? b->tensor : a->tensor;
      const fv_mem_buf *ob = sa == 0 ? b : a;
      int w = x.prod[out] >= 0 ? x.pos[x.prod[out]] : -1, c = w >= 0 ? x.chain[p->steps[w]] : -1;
      int last_read = -1, early = 1;
      for (int s = 0; s < S; s++) {
        const fv_node *n = &g->nodes[p->steps[s]];
        for (int k = 0; k < n->num_inputs; k++)
          if (tensor_root(g, n->inputs[k]) == in) {
            last_read = s;
            if (c >= 0 && s >= x.c0[c] && (x.chain[p->steps[s]] != c || s >= w)) early = 0;
          }
      }
      int ok;
      if (c < 0) {
        ok = last_read < w;
        if (!ok && last_read == w) {
          const fv_node *n = &g->nodes[p->steps[w]];
          for (int k = 0; k < n->num_inputs; k++)
            ok |= tensor_root(g, n->inputs[k]) == in && test_elementwise(n) && p->elem_size[in] == p->elem_size[out] &&
                  fv_tensor_count(&g->tensors[in]) == fv_tensor_count(&g->tensors[out]);
        }
      } else {
        int hold = ob->hold >= 0 ? p->bufs[ob->hold].rows : 0;
        ok = last_read < x.c0[c] || (early && simulate_hold(&x, c, in, out, hold));
        int64_t row_bytes = fv_tensor_count(&g->tensors[out]) / height(g, out) * p->elem_size[out];
        if (ob->hold >= 0 && p->bufs[ob->hold].bytes < hold * row_bytes) ok = 0;
      }
      if (!ok) problem("state output %s overwrites %s while it is read", g->tensors[out].name, g->tensors[in].name);
    }
  }
out:
  free(x.pos), free(x.chain), free(x.prod), free(x.c0), free(x.c1), free(x.whole), free(x.band);
}

/* ---- tile plans: rows needed, from the kernels ------------------------------ */

/* Rows of input k that output row r of n reads, written from the operator
 * definitions; returns their count (into rows[]). */
static int needed_rows(const fv_graph *g, const fv_node *n, int k, int r, int *rows) {
  int hx = (int)height(g, n->inputs[k]), count = 0;
  switch (n->op) {
  case FV_OP_CONV: case FV_OP_MAXPOOL: case FV_OP_AVGPOOL: {
    int d = n->op == FV_OP_CONV ? n->attrs.dilation[0] : 1;
    for (int j = 0; j < n->attrs.kernel[0]; j++) {
      int ri = r * n->attrs.stride[0] - n->attrs.pads[0] + j * d;
      if (ri >= 0 && ri < hx) rows[count++] = ri;
    }
    return count;
  }
  case FV_OP_SPACE_TO_DEPTH:
    for (int j = 0; j < n->attrs.block; j++) rows[count++] = r * n->attrs.block + j;
    return count;
  case FV_OP_DEPTH_TO_SPACE:
    rows[0] = r / n->attrs.block;
    return 1;
  case FV_OP_RESIZE: case FV_OP_UPSAMPLE: {
    /* the zoo and the synthetic graphs: nearest, asymmetric, floor */
    assert_int_equal(n->attrs.coord, FV_COORD_ASYMMETRIC);
    assert_int_equal(n->attrs.nearest, FV_NEAREST_FLOOR);
    int ri = (int)floor((double)r / (double)n->attrs.scale_h);
    rows[0] = ri < hx ? ri : hx - 1;
    return 1;
  }
  default:
    rows[0] = hx == 1 ? 0 : r;
    return 1;
  }
}

static void check_tiles(const fv_graph *g, const fv_tile_plan *tp) {
  int rows[64];
  for (int c = 0; c < tp->num_chains; c++) {
    const fv_tile_chain *ch = &tp->chains[c];
    int64_t extra = 0;
    for (int j = 0; j < ch->num_nodes; j++) {
      const fv_node *n = &g->nodes[ch->nodes[j]];
      int y = tensor_root(g, n->outputs[0]);
      int ky = fv_tile_find(ch, y);
      if (ky < 0) { problem("chain %d: %s missing", c, g->tensors[y].name); continue; }
      int64_t hy = height(g, y), computed = 0;
      for (int b = 0; b < ch->num_bands; b++) {
        int y0, y1;
        band_rows_of(ch, b, y, &y0, &y1);
        computed += y1 - y0;
        if (ch->tensors[ky].kind == FV_TILE_FULL_OUT || ch->tensors[ky].kind == FV_TILE_BOTH) {
          int s0, s1;
          share(hy, ch->num_bands, b, &s0, &s1);
          if (s0 < s1 && (s0 < y0 || s1 > y1)) problem("chain %d band %d: %s computes %d-%d, its share is %d-%d", c, b, g->tensors[y].name, y0, y1, s0, s1);
        }
        if (ch->tensors[ky].kind == FV_TILE_BAND || ch->tensors[ky].kind == FV_TILE_BOTH)
          if (y1 - y0 > ch->tensors[ky].rows) problem("chain %d: %s band %d exceeds its buffer", c, g->tensors[y].name, b);
        for (int k = 0; k < n->num_inputs; k++) {
          int xt = tensor_root(g, n->inputs[k]);
          if (xt < 0 || is_const_t(g, xt)) continue;
          int kx = fv_tile_find(ch, xt);
          if (kx < 0) { problem("chain %d: input %s missing", c, g->tensors[xt].name); continue; }
          int x0, x1;
          band_rows_of(ch, b, xt, &x0, &x1);
          if ((ch->tensors[kx].kind == FV_TILE_BAND || ch->tensors[kx].kind == FV_TILE_BOTH) && x1 - x0 > ch->tensors[kx].rows)
            problem("chain %d: %s band %d exceeds its buffer", c, g->tensors[xt].name, b);
          for (int r = y0; r < y1; r++) {
            int m = needed_rows(g, n, k, r, rows);
            for (int q = 0; q < m; q++)
              if (rows[q] < x0 || rows[q] >= x1)
                problem("chain %d band %d: %s row %d needs %s row %d, the band has %d-%d", c, b, n->name, r,
                        g->tensors[xt].name, rows[q], x0, x1);
          }
        }
      }
      if (n->macs > 0 && computed > hy) extra += (computed - hy) * n->macs / hy;
      if (computed < hy && (ch->tensors[ky].kind == FV_TILE_FULL_OUT || ch->tensors[ky].kind == FV_TILE_BOTH))
        problem("chain %d: %s computes %lld of %lld rows", c, g->tensors[y].name, (long long)computed, (long long)hy);
    }
    if (extra != ch->extra_macs) problem("chain %d: recompute %lld, counted here %lld", c, (long long)ch->extra_macs, (long long)extra);
  }
}

/* ---- graphs --------------------------------------------------------------- */

static const char *model_path(const char *name, char *buf, size_t size) {
  snprintf(buf, size, "models/%s.onnx", name);
  if (access(buf, R_OK) == 0) return buf;
  char exe[4096];
  ssize_t n = readlink("/proc/self/exe", exe, sizeof exe - 1);
  if (n > 0) {
    exe[n] = 0;
    for (int upn = 0; upn < 5; upn++) {
      char *slash = strrchr(exe, '/');
      if (!slash) break;
      *slash = 0;
      snprintf(buf, size, "%s/models/%s.onnx", exe, name);
      if (access(buf, R_OK) == 0) return buf;
    }
  }
  fail_msg("models/%s.onnx not found (run from the repository root)", name);
  return NULL;
}

static void load_model(const char *name, int w, int h, fv_graph *g) {
  char path[4200];
  fv_error err = {0};
  fv_bind bind = {.height = h, .width = w};
  model_path(name, path, sizeof path);
  if (fv_onnx_load(path, g, &err) || fv_graph_prepare(g, &bind, &err)) fail_msg("%s", err.msg);
}

static void board(const char *name, fv_board *b) {
  fv_error err = {0};
  if (fv_board_load(name, b, &err)) fail_msg("%s", err.msg);
}

/* Plans with the given element sizes and checks both plans and the tiles. */
static void plan_and_check(const fv_graph *g, const int *elem, const fv_board *bd, int io_caller, int band_rows,
                           fv_model_plan *mp) {
  fv_error err = {0};
  fv_plan_config cfg = {.act_bytes = 0, .elem_size = elem, .board = bd, .io_caller = io_caller, .band_rows = band_rows};
  if (fv_plan_model(g, &cfg, mp, &err)) fail_msg("%s", err.msg);
  problems = 0;
  check_plan(g, NULL, &mp->untiled, io_caller);
  check_plan(g, &mp->tiles, &mp->tiled, io_caller);
  check_tiles(g, &mp->tiles);
  if (problems) fail_msg("%s: %d problems", g->path, problems);
  assert_int_equal(fv_mem_plan_verify(g, NULL, &mp->untiled, &err), FV_OK);
  assert_int_equal(fv_mem_plan_verify(g, &mp->tiles, &mp->tiled, &err), FV_OK);
}

/* Synthetic graphs, built as the importer would and then prepared. */
static int syn_tensor(fv_graph *g, const char *name, int c, int h, int w) {
  int t = fv_graph_add_tensor(g, name);
  assert_true(t >= 0);
  g->tensors[t].rank = 4;
  g->tensors[t].dims[0] = 1, g->tensors[t].dims[1] = c, g->tensors[t].dims[2] = h, g->tensors[t].dims[3] = w;
  return t;
}

static int syn_const(fv_graph *g, const char *name, int rank, const int64_t *dims, float value) {
  int t = fv_graph_add_tensor(g, name);
  assert_true(t >= 0);
  g->tensors[t].rank = rank;
  int64_t count = 1;
  for (int i = 0; i < rank; i++) g->tensors[t].dims[i] = dims[i], count *= dims[i];
  float *d = malloc((size_t)count * sizeof *d);
  assert_non_null(d);
  for (int64_t i = 0; i < count; i++) d[i] = value;
  g->tensors[t].data = d;
  return t;
}

static int syn_node(fv_graph *g, fv_op op, const char *name, int num_inputs, const int *inputs) {
  char out[128];
  snprintf(out, sizeof out, "%s.out", name);
  int y = fv_graph_add_tensor(g, out), n = fv_graph_add_node(g, op, name);
  assert_true(y >= 0 && n >= 0);
  fv_node *nd = &g->nodes[n];
  nd->num_inputs = num_inputs;
  for (int k = 0; k < num_inputs; k++) nd->inputs[k] = inputs[k];
  nd->num_outputs = 1, nd->outputs[0] = y;
  nd->attrs.stride[0] = nd->attrs.stride[1] = nd->attrs.dilation[0] = nd->attrs.dilation[1] = nd->attrs.group = 1;
  g->tensors[y].producer = n;
  return y;
}

static int syn_conv(fv_graph *g, const char *name, int x, int cin, int cout, int k) {
  char wn[128];
  snprintf(wn, sizeof wn, "%s.w", name);
  int64_t wd[4] = {cout, cin, k, k};
  int w = syn_const(g, wn, 4, wd, 0.01f);
  int in[2] = {x, w};
  int y = syn_node(g, FV_OP_CONV, name, 2, in);
  fv_node *nd = &g->nodes[g->num_nodes - 1];
  nd->attrs.kernel[0] = nd->attrs.kernel[1] = k;
  for (int i = 0; i < 4; i++) nd->attrs.pads[i] = k / 2;
  return y;
}

static int syn1(fv_graph *g, fv_op op, const char *name, int x) { return syn_node(g, op, name, 1, &x); }
static int syn2(fv_graph *g, fv_op op, const char *name, int a, int b) {
  int in[2] = {a, b};
  return syn_node(g, op, name, 2, in);
}

static void syn_begin(fv_graph *g) {
  memset(g, 0, sizeof *g);
  g->path = strdup("synthetic");
  g->opset = 13;
}

static void syn_io(fv_graph *g, const int *in, int ni, const int *out, int no) {
  g->inputs = malloc(((size_t)ni + 1) * sizeof *g->inputs);
  g->outputs = malloc(((size_t)no + 1) * sizeof *g->outputs);
  assert_true(g->inputs && g->outputs);
  memcpy(g->inputs, in, (size_t)ni * sizeof *in);
  memcpy(g->outputs, out, (size_t)no * sizeof *out);
  g->num_inputs = ni, g->num_outputs = no;
}

static void syn_prepare(fv_graph *g) {
  fv_error err = {0};
  fv_bind bind = {0};
  if (fv_graph_prepare(g, &bind, &err)) fail_msg("%s", err.msg);
}

static int *uniform(const fv_graph *g, int bytes) {
  int *e = malloc(((size_t)g->num_tensors + 1) * sizeof *e);
  assert_non_null(e);
  fv_plan_elem_sizes(g, bytes, e);
  return e;
}

static int buf_of(const fv_mem_plan *p, const fv_graph *g, const char *tensor, int band) {
  int t = fv_graph_find_tensor(g, tensor);
  assert_true(t >= 0);
  return band ? p->tensor_band[t] : p->tensor_buf[t];
}

static int inplace_target(const fv_mem_plan *p, const fv_graph *g, const char *tensor, int band) {
  int b = buf_of(p, g, tensor, band);
  assert_true(b >= 0);
  return p->bufs[b].inplace_of < 0 ? -1 : p->bufs[p->bufs[b].inplace_of].tensor;
}

/* ---- tests ---------------------------------------------------------------- */

static void test_boards(void **state) {
  (void)state;
  static const char *const names[] = {"a53", "a55", "a76", "armv7", "host", "host-avx2", "xr2"};
  for (size_t i = 0; i < sizeof names / sizeof names[0]; i++) {
    fv_board b;
    board(names[i], &b);
    assert_string_equal(b.name, names[i]);
    assert_true(b.cores >= 1 && b.l1d_kb >= 16 && b.l2_kb >= 64 && b.clock_mhz > 100);
    assert_true(b.desc[0] && b.arch[0]);
  }
  fv_board b;
  board("xr2", &b);
  assert_string_equal(b.desc, "XR2-class Cortex-A78");
  assert_string_equal(b.arch, "aarch64");
  assert_int_equal(b.cores, 4);
  assert_int_equal(b.l1d_kb, 64);
  assert_int_equal(b.l2_kb, 512);
  assert_int_equal(b.l3_kb, 4096);
  assert_int_equal(b.dotprod, 1);
  assert_int_equal(b.fp16, 1);
  assert_int_equal(b.clock_mhz, 2400);
  assert_string_equal(b.cflags, "-march=armv8.2-a+dotprod+fp16 -mtune=cortex-a78");
  board("a53", &b);
  assert_int_equal(b.l3_kb, 0);
  assert_int_equal(b.dotprod, 0);
  fv_error err = {0};
  const char *good = "# c\nBOARD_DESC := d # note\nBOARD_ARCH := aarch64\nBOARD_CFLAGS := -O2\nBOARD_CORES ?= 2\n"
                     "BOARD_L1D_KB := 32\nBOARD_L2_KB := 256\nBOARD_L3_KB := 0\nBOARD_DOTPROD := 1\nBOARD_FP16 := 0\n"
                     "BOARD_CLOCK_MHZ = 1000\n";
  assert_int_equal(fv_board_parse(good, "t", "t.mk", &b, &err), FV_OK);
  assert_string_equal(b.desc, "d");
  assert_int_equal(b.cores, 2);
  assert_int_equal(b.clock_mhz, 1000);
  assert_int_equal(fv_board_parse("BOARD_DESC := d\n", "t", "t.mk", &b, &err), FV_ERR_FORMAT);
  assert_non_null(strstr(err.msg, "missing"));
  char bad[1024];
  snprintf(bad, sizeof bad, "%s", good);
  memcpy(strstr(bad, "256"), "2x6", 3);
  assert_int_equal(fv_board_parse(bad, "t", "t.mk", &b, &err), FV_ERR_FORMAT);
  assert_non_null(strstr(err.msg, "BOARD_L2_KB"));
  /* a long BOARD_CFLAGS fits its field; one past it is an error, not a truncation */
  char longer[2048], flags[300];
  memset(flags, 'x', sizeof flags);
  flags[250] = 0;
  snprintf(longer, sizeof longer, "%sBOARD_CFLAGS := -%s\n", good, flags);
  assert_int_equal(fv_board_parse(longer, "t", "t.mk", &b, &err), FV_OK);
  assert_int_equal(strlen(b.cflags), 251);
  flags[250] = 'x', flags[299] = 0;
  snprintf(longer, sizeof longer, "%sBOARD_CFLAGS := -%s\n", good, flags);
  assert_int_equal(fv_board_parse(longer, "t", "t.mk", &b, &err), FV_ERR_FORMAT);
  assert_int_equal(fv_board_load("no-such-board", &b, &err), FV_ERR_IO);
  assert_int_equal(fv_board_load("../etc", &b, &err), FV_ERR_ARG);
  /* the x86 tier the code generator caps its variants at */
  board("host", &b);
  assert_int_equal(fv_board_x86_tier(&b), FV_X86_HOST);
  board("host-avx2", &b);
  assert_int_equal(fv_board_x86_tier(&b), FV_X86_AVX2);
  static const struct { const char *flags; fv_x86_tier tier; } tiers[] = {
      {"-O2", FV_X86_HOST},          {"-march=native", FV_X86_HOST},       {"-march=x86-64-v4", FV_X86_AVX512},
      {"-march=x86-64", FV_X86_SSE}, {"-march=znver3 -O2", FV_X86_AVX2},    {"-march=haswell -march=icelake-server", FV_X86_AVX512},
      {"-march=znver4 -mno-avx512f", FV_X86_AVX2}, {"-march=haswell -mno-avx2", FV_X86_SSE}, {"-march=haswel", FV_X86_HOST},
      {"-march=alderlake", FV_X86_AVXVNNI}, {"-march=haswell -mavxvnni", FV_X86_AVXVNNI},
      {"-march=alderlake -mno-avxvnni", FV_X86_AVX2}, {"-march=alderlake -mno-avx2", FV_X86_SSE},
      {"-march=x86-64 -mavxvnni", FV_X86_SSE}, {"-march=znver4 -mno-avxvnni", FV_X86_AVX512},
  };
  for (size_t i = 0; i < sizeof tiers / sizeof tiers[0]; i++) {
    snprintf(b.cflags, sizeof b.cflags, "%s", tiers[i].flags);
    assert_int_equal(fv_board_x86_tier(&b), tiers[i].tier);
  }
}

/* In place: Exp over a Conv's output, Add over its dead operand, a broadcast
 * operand never, a graph output never; a fused Relu is no node at all. */
static void test_inplace(void **state) {
  (void)state;
  fv_graph g;
  syn_begin(&g);
  int x = syn_tensor(&g, "x", 4, 16, 16), gain = syn_tensor(&g, "gain", 1, 1, 1);
  int a = syn_conv(&g, "conv", x, 4, 4, 3);
  a = syn1(&g, FV_OP_RELU, "relu", a);                 /* fuses into conv */
  int b = syn1(&g, FV_OP_EXP, "exp", a);               /* over a */
  int c = syn1(&g, FV_OP_LOG, "log", b);               /* b is read again: no */
  int d = syn2(&g, FV_OP_ADD, "add", c, b);            /* over c (first dead operand) */
  int e = syn2(&g, FV_OP_MUL, "mul", d, gain);         /* over d, never over gain */
  int f = syn1(&g, FV_OP_NEG, "neg", e);               /* e is a graph output: no */
  int ins[2] = {x, gain}, outs[2] = {e, f};
  syn_io(&g, ins, 2, outs, 2);
  syn_prepare(&g);
  int *elem = uniform(&g, 4);
  fv_model_plan mp;
  plan_and_check(&g, elem, NULL, 0, 0, &mp);
  const fv_mem_plan *p = &mp.untiled;
  assert_int_equal(p->num_steps, 6); /* conv+relu, exp, log, add, mul, neg */
  assert_int_equal(g.nodes[p->steps[0]].act.op, FV_UNARY_RELU);
  assert_int_equal(inplace_target(p, &g, "relu.out", 0), -1);
  assert_int_equal(inplace_target(p, &g, "exp.out", 0), fv_graph_find_tensor(&g, "relu.out"));
  assert_int_equal(inplace_target(p, &g, "log.out", 0), -1);
  assert_int_equal(inplace_target(p, &g, "add.out", 0), fv_graph_find_tensor(&g, "log.out"));
  assert_int_equal(inplace_target(p, &g, "mul.out", 0), fv_graph_find_tensor(&g, "add.out"));
  assert_int_equal(inplace_target(p, &g, "neg.out", 0), -1);
  assert_int_equal(p->bufs[buf_of(p, &g, "mul.out", 0)].offset, p->bufs[buf_of(p, &g, "add.out", 0)].offset);
  fv_model_plan_free(&mp);
  /* the same with bands: the chain's band buffers share the same way */
  fv_board bd;
  board("xr2", &bd);
  plan_and_check(&g, elem, &bd, 0, 4, &mp);
  assert_int_equal(mp.tiles.num_chains, 1);
  assert_int_equal(inplace_target(&mp.tiled, &g, "exp.out", 1), fv_graph_find_tensor(&g, "relu.out"));
  assert_int_equal(inplace_target(&mp.tiled, &g, "add.out", 1), fv_graph_find_tensor(&g, "log.out"));
  fv_model_plan_free(&mp);
  /* mixed sizes: an f32 Exp over an int8 tensor cannot share */
  elem[fv_graph_find_tensor(&g, "exp.out")] = 1;
  plan_and_check(&g, elem, NULL, 0, 0, &mp);
  assert_int_equal(inplace_target(&mp.untiled, &g, "exp.out", 0), -1);
  fv_model_plan_free(&mp);
  free(elem);
  (void)b, (void)c, (void)d, (void)f;
  fv_graph_free(&g);
}

/* A recurrent block: the state input is read by a Concat, the state output
 * written two convolutions later. */
static void build_recurrent(fv_graph *g, int read_late) {
  syn_begin(g);
  int x = syn_tensor(g, "x", 4, 32, 24), s_in = syn_tensor(g, "s_in", 4, 32, 24);
  int a = syn_conv(g, "conv_x", x, 4, 4, 3);
  int in[2] = {a, s_in};
  int cat = syn_node(g, FV_OP_CONCAT, "cat", 2, in);
  g->nodes[g->num_nodes - 1].attrs.axis = 1;
  int h1 = syn_conv(g, "conv_h1", cat, 8, 4, 3);
  int s_out = syn_conv(g, "conv_h2", h1, 4, 4, 3);
  int y = syn_conv(g, "conv_y", s_out, 4, 4, 3);
  if (read_late) y = syn2(g, FV_OP_ADD, "late", y, s_in);
  int ins[2] = {x, s_in}, outs[2] = {y, s_out};
  syn_io(g, ins, 2, outs, 2);
  g->states = malloc(sizeof *g->states);
  assert_non_null(g->states);
  g->states[0] = (fv_state_pair){s_in, s_out};
  g->num_states = 1;
  syn_prepare(g);
}

static void test_state(void **state) {
  (void)state;
  fv_graph g;
  fv_board bd;
  board("xr2", &bd);
  fv_model_plan mp;
  /* the input is dead before the output is written: the output goes into the slot */
  build_recurrent(&g, 0);
  int *elem = uniform(&g, 1);
  plan_and_check(&g, elem, NULL, 0, 0, &mp);
  int bo = buf_of(&mp.untiled, &g, "conv_h2.out", 0), bi = buf_of(&mp.untiled, &g, "s_in", 0);
  assert_int_equal(mp.untiled.bufs[bo].region, FV_REGION_STATE);
  assert_int_equal(mp.untiled.bufs[bo].offset, mp.untiled.bufs[bi].offset);
  assert_int_equal(mp.untiled.state_size, up(4 * 32 * 24, 64));
  fv_model_plan_free(&mp);
  /* bands: the halo of two 3x3 convs means later bands still read rows the
   * earlier band's output covers: held back, the slot still shared */
  plan_and_check(&g, elem, &bd, 0, 8, &mp);
  assert_int_equal(mp.tiles.num_chains, 1);
  bo = buf_of(&mp.tiled, &g, "conv_h2.out", 0);
  assert_int_equal(mp.tiled.bufs[bo].region, FV_REGION_STATE);
  assert_true(mp.tiled.bufs[bo].hold >= 0);
  /* the output also feeds conv_y, so s_in is read 3 rows beyond the share */
  assert_int_equal(mp.tiled.bufs[mp.tiled.bufs[bo].hold].rows, 3);
  fv_model_plan_free(&mp);
  free(elem);
  fv_graph_free(&g);
  /* the input is read after the output is written: planned in the arena, copied */
  build_recurrent(&g, 1);
  elem = uniform(&g, 1);
  plan_and_check(&g, elem, NULL, 0, 0, &mp);
  bo = buf_of(&mp.untiled, &g, "conv_h2.out", 0);
  assert_int_equal(mp.untiled.bufs[bo].region, FV_REGION_ARENA);
  assert_true(mp.untiled.bufs[bo].state_copy);
  assert_int_equal(mp.untiled.bufs[bo].last, mp.untiled.num_steps - 1);
  fv_model_plan_free(&mp);
  plan_and_check(&g, elem, &bd, 1, 8, &mp);
  bo = buf_of(&mp.tiled, &g, "conv_h2.out", 0);
  assert_true(mp.tiled.bufs[bo].state_copy);
  fv_model_plan_free(&mp);
  free(elem);
  fv_graph_free(&g);
}

/* Band buffers hold the band plus the halo of every kernel downstream. */
static void test_chain_rows(void **state) {
  (void)state;
  fv_graph g;
  syn_begin(&g);
  int x = syn_tensor(&g, "x", 2, 64, 32);
  int t1 = syn_conv(&g, "c1", x, 2, 3, 3);
  int t2 = syn_conv(&g, "c2", t1, 3, 3, 5);
  int t3 = syn_conv(&g, "c3", t2, 3, 2, 3);
  int t4 = syn_conv(&g, "c4", t3, 2, 2, 1);
  syn_io(&g, &x, 1, &t4, 1);
  syn_prepare(&g);
  int *elem = uniform(&g, 1);
  fv_board bd;
  board("xr2", &bd);
  fv_model_plan mp;
  plan_and_check(&g, elem, &bd, 0, 8, &mp);
  assert_int_equal(mp.tiles.num_chains, 1);
  const fv_tile_chain *c = &mp.tiles.chains[0];
  assert_int_equal(c->num_bands, 8);
  /* rows = band + sum of (k - 1) over the kernels after the tensor */
  static const struct { const char *name; int rows; } want[] = {
      {"c1.out", 8 + 4 + 2 + 0}, {"c2.out", 8 + 2 + 0}, {"c3.out", 8 + 0}, {"x", 8 + 4 + 2 + 0 + 2}};
  for (size_t i = 0; i < sizeof want / sizeof want[0]; i++) {
    int k = fv_tile_find(c, fv_graph_find_tensor(&g, want[i].name));
    assert_true(k >= 0);
    assert_int_equal(c->tensors[k].rows, want[i].rows);
  }
  assert_int_equal(c->tensors[fv_tile_find(c, fv_graph_find_tensor(&g, "c4.out"))].kind, FV_TILE_FULL_OUT);
  assert_int_equal(c->tensors[fv_tile_find(c, fv_graph_find_tensor(&g, "c1.out"))].kind, FV_TILE_BAND);
  /* recompute: c1 computes 6 extra rows per interior band (4 + 2 halo), c2 2 */
  assert_true(c->extra_macs > 0);
  fv_model_plan_free(&mp);
  /* chosen band heights: every chain within the recompute cap */
  plan_and_check(&g, elem, &bd, 0, 0, &mp);
  for (int i = 0; i < mp.tiles.num_chains; i++)
    assert_true((double)mp.tiles.chains[i].extra_macs <= FV_TILE_MAX_RECOMPUTE * (double)mp.tiles.chains[i].macs);
  fv_model_plan_free(&mp);
  free(elem);
  (void)t1, (void)t2, (void)t3;
  fv_graph_free(&g);
}

/* A small U: SpaceToDepth, two convs (the second the skip), a max pooling of
 * kernel k (stride 2, padding pad), a conv, nearest upsampling by 2, Concat
 * with the skip, a conv, DepthToSpace, a residual Add. */
static void chain_shapes_graph(fv_graph *g, int k, int pad) {
  syn_begin(g);
  int x = syn_tensor(g, "x", 3, 32, 16);
  int s2d = syn1(g, FV_OP_SPACE_TO_DEPTH, "s2d", x);
  g->nodes[g->num_nodes - 1].attrs.block = 2;
  int a = syn_conv(g, "ca", s2d, 12, 12, 3);
  int skip = syn_conv(g, "cb", a, 12, 8, 3);
  int pool = syn1(g, FV_OP_MAXPOOL, "pool", skip);
  fv_node *pn = &g->nodes[g->num_nodes - 1];
  pn->attrs.kernel[0] = pn->attrs.kernel[1] = k;
  pn->attrs.stride[0] = pn->attrs.stride[1] = 2;
  for (int i = 0; i < 4; i++) pn->attrs.pads[i] = pad;
  int low = syn_conv(g, "cl", pool, 8, 8, 3);
  int64_t sd[1] = {4};
  int scales = syn_const(g, "scales", 1, sd, 2.0f);
  ((float *)g->tensors[scales].data)[0] = ((float *)g->tensors[scales].data)[1] = 1.0f;
  int rin[3] = {low, -1, scales};
  int upt = syn_node(g, FV_OP_RESIZE, "up", 3, rin);
  fv_node *rn = &g->nodes[g->num_nodes - 1];
  rn->attrs.resize_mode = FV_RESIZE_NEAREST, rn->attrs.coord = FV_COORD_ASYMMETRIC, rn->attrs.nearest = FV_NEAREST_FLOOR;
  int cin[2] = {upt, skip};
  int cat = syn_node(g, FV_OP_CONCAT, "cat", 2, cin);
  g->nodes[g->num_nodes - 1].attrs.axis = 1;
  int d = syn_conv(g, "cd", cat, 16, 12, 3);
  int d2s = syn1(g, FV_OP_DEPTH_TO_SPACE, "d2s", d);
  g->nodes[g->num_nodes - 1].attrs.block = 2;
  int y = syn2(g, FV_OP_ADD, "res", d2s, x);
  syn_io(g, &x, 1, &y, 1);
  syn_prepare(g);
  (void)cat, (void)d2s;
}

/* SpaceToDepth, DepthToSpace and nearest upsampling inside chains; a skip
 * consumed after a pooling that ends chains (3x3/2) stays whole. */
static void test_chain_shapes(void **state) {
  (void)state;
  fv_graph g;
  chain_shapes_graph(&g, 3, 1);
  int *elem = uniform(&g, 2);
  fv_board bd;
  board("a55", &bd);
  fv_model_plan mp;
  for (int rows = 2; rows <= 12; rows += 5) {
    plan_and_check(&g, elem, &bd, rows & 1, rows, &mp);
    assert_true(mp.tiles.num_chains >= 2);
    /* the skip: produced before the pooling, read after the upsampling */
    int sk = fv_graph_find_tensor(&g, "cb.out");
    int c0 = mp.tiles.node_chain[g.tensors[sk].producer];
    assert_true(c0 >= 0);
    assert_int_equal(mp.tiles.chains[c0].tensors[fv_tile_find(&mp.tiles.chains[c0], sk)].kind, FV_TILE_FULL_OUT);
    assert_true(mp.tiled.tensor_buf[sk] >= 0);
    /* the upsampled tensor lives in a band buffer only */
    int ut = fv_graph_find_tensor(&g, "up.out");
    assert_int_equal(mp.tiled.tensor_buf[ut], -1);
    assert_true(mp.tiled.tensor_band[ut] >= 0);
    fv_model_plan_free(&mp);
  }
  free(elem);
  fv_graph_free(&g);
}

/* A 2x2/2 pooling runs in bands: with any span (forced bands) the whole U is
 * one chain and the skip a band buffer; fv_tile_opts.span 1 ends the chains at
 * the pooling and the upsampling, span 2 lets one chain take both. */
static void test_chain_spans_levels(void **state) {
  (void)state;
  fv_graph g;
  chain_shapes_graph(&g, 2, 0);
  int *elem = uniform(&g, 2);
  fv_board bd;
  board("a55", &bd);
  const int sk = fv_graph_find_tensor(&g, "cb.out"), pool = g.tensors[fv_graph_find_tensor(&g, "pool.out")].producer;
  const int up = g.tensors[fv_graph_find_tensor(&g, "up.out")].producer;
  fv_model_plan mp;
  for (int rows = 1; rows <= 12; rows += 5) {
    plan_and_check(&g, elem, &bd, rows & 1, rows, &mp);
    assert_int_equal(mp.tiles.num_chains, 1);
    assert_int_equal(mp.tiles.node_chain[pool], 0);
    assert_int_equal(mp.tiles.node_chain[up], 0);
    assert_int_equal(mp.tiled.tensor_buf[sk], -1);
    assert_true(mp.tiled.tensor_band[sk] >= 0);
    fv_model_plan_free(&mp);
  }
  for (int span = 1; span <= 2; span++) {
    fv_tile_opts to = {.elem_size = elem, .board = &bd, .band_rows = 4, .span = span};
    fv_tile_plan tp;
    fv_error err = {0};
    assert_int_equal(fv_tile_plan_build(&g, &to, &tp, &err), FV_OK);
    assert_int_equal(tp.node_chain[pool] >= 0, span == 2);
    assert_int_equal(tp.node_chain[up] >= 0, span == 2);
    fv_tile_plan_free(&tp);
  }
  free(elem);
  fv_graph_free(&g);
}

/* The zoo at two sizes, with the precisions the int8 path assigns (input and
 * output stages f32, Convert buffers between) and a uniform fp16. */
static void zoo_case(const char *name, int w, int h) {
  fv_graph g;
  fv_board bd;
  board("xr2", &bd);
  load_model(name, w, h, &g);
  int *e16 = uniform(&g, 2);
  fv_model_plan mp;
  plan_and_check(&g, e16, &bd, 0, 0, &mp);
  fv_model_plan_free(&mp);
  free(e16);
  fv_graph_set_precision(&g, FV_MODE_INT8, NULL);
  fv_error err = {0};
  assert_int_equal(fv_graph_insert_conversions(&g, &err), FV_OK);
  int *e8 = malloc(((size_t)g.num_tensors + 1) * sizeof *e8);
  assert_non_null(e8);
  fv_plan_elem_sizes_from_storage(&g, e8);
  for (int io = 0; io < 2; io++) {
    plan_and_check(&g, e8, &bd, io, 0, &mp);
    print_message("%-9s %4dx%-4d int8 io %-6s: arena %9lld (bound %9lld) -> tiled %9lld, %d chains, state %lld\n", name,
                  w, h, io ? "caller" : "arena", (long long)mp.untiled.arena_size, (long long)mp.untiled.lower_bound,
                  (long long)mp.tiled.arena_size, mp.tiles.num_chains, (long long)mp.tiled.state_size);
    assert_true(mp.tiled.arena_size <= mp.untiled.arena_size);
    fv_model_plan_free(&mp);
  }
  free(e8);
  fv_graph_free(&g);
}

static void test_zoo_128(void **state) {
  (void)state;
  static const char *const names[] = {"rdae8", "rdae16", "rdae32", "unet16", "deepfocus"};
  for (size_t i = 0; i < sizeof names / sizeof names[0]; i++) zoo_case(names[i], 128, 128);
}

static void test_zoo_720p(void **state) {
  (void)state;
  static const char *const names[] = {"rdae8", "rdae16", "rdae32", "unet16", "deepfocus"};
  for (size_t i = 0; i < sizeof names / sizeof names[0]; i++) zoo_case(names[i], 1280, 720);
}

/* The target: bands cut DeepFocus's 1024x1024 arena at least 10x
 * when the frame buffers are the caller's (include/fovea/model.h). */
static void test_deepfocus_1024(void **state) {
  (void)state;
  fv_graph g;
  fv_board bd;
  board("xr2", &bd);
  load_model("deepfocus", 1024, 1024, &g);
  fv_graph_set_precision(&g, FV_MODE_INT8, NULL);
  fv_error err = {0};
  assert_int_equal(fv_graph_insert_conversions(&g, &err), FV_OK);
  int *e8 = malloc(((size_t)g.num_tensors + 1) * sizeof *e8);
  assert_non_null(e8);
  fv_plan_elem_sizes_from_storage(&g, e8);
  fv_model_plan mp;
  plan_and_check(&g, e8, &bd, 1, 0, &mp);
  print_message("deepfocus 1024x1024 caller I/O: untiled %lld, tiled %lld (%.1fx), recompute %+.1f%%\n",
                (long long)mp.untiled.arena_size, (long long)mp.tiled.arena_size,
                (double)mp.untiled.arena_size / (double)mp.tiled.arena_size,
                100.0 * (double)mp.tiles.extra_macs / (double)mp.tiles.total_macs);
  assert_true(mp.tiled.arena_size * 10 <= mp.untiled.arena_size);
  fv_model_plan_free(&mp);
  free(e8);
  fv_graph_free(&g);
}

/* The planner's verifier and the checker here both reject broken plans. */
static void test_verifier_rejects(void **state) {
  (void)state;
  fv_graph g;
  fv_board bd;
  board("xr2", &bd);
  load_model("rdae16", 128, 128, &g);
  int *elem = uniform(&g, 1);
  fv_model_plan mp;
  plan_and_check(&g, elem, &bd, 0, 0, &mp);
  fv_error err = {0};
  quiet = 1;  /* the problems below are the point */
  for (int which = 0; which < 2; which++) {
    const fv_tile_plan *tp = which ? &mp.tiles : NULL;
    fv_mem_plan good = which ? mp.tiled : mp.untiled, bad;
    fv_mem_buf *copy = malloc((size_t)good.num_bufs * sizeof *copy);
    assert_non_null(copy);
    /* two arena buffers live at once, made to overlap */
    int a = -1, b = -1;
    for (int i = 0; i < good.num_bufs && b < 0; i++)
      for (int j = i + 1; j < good.num_bufs && b < 0; j++) {
        const fv_mem_buf *x = &good.bufs[i], *y = &good.bufs[j];
        if (x->region == FV_REGION_ARENA && y->region == FV_REGION_ARENA && x->first <= y->last && y->first <= x->last &&
            x->offset != y->offset && x->inplace_of != j && y->inplace_of != i)
          a = i, b = j;
      }
    assert_true(b >= 0);
    for (int m = 0; m < 4; m++) {
      memcpy(copy, good.bufs, (size_t)good.num_bufs * sizeof *copy);
      bad = good;
      bad.bufs = copy;
      if (m == 0) copy[b].offset = copy[a].offset;
      if (m == 1) copy[a].offset += 8;
      if (m == 2) bad.arena_size -= bad.align;
      if (m == 3) { /* claim the longest-lived arena buffer dies at once */
        int longest = a;
        for (int i = 0; i < good.num_bufs; i++)
          if (copy[i].region == FV_REGION_ARENA && copy[i].last - copy[i].first > copy[longest].last - copy[longest].first) longest = i;
        copy[longest].last = copy[longest].first;
      }
      assert_int_not_equal(fv_mem_plan_verify(&g, tp, &bad, &err), FV_OK);
      problems = 0;
      check_plan(&g, tp, &bad, 0);
      assert_true(problems > 0);
    }
    free(copy);
  }
  quiet = 0;
  fv_model_plan_free(&mp);
  free(elem);
  fv_graph_free(&g);
}

/* fv_tensor_count never overflows (it saturates), fv_tensor_count_checked
 * refuses past FV_MAX_ELEMS and unbound dims (codegen/ir.h). */
static void test_tensor_count_bounds(void **state) {
  (void)state;
  fv_tensor t = {.rank = 4, .dims = {1, 3, 1 << 20, 1 << 20}};
  int64_t n = 0;
  assert_int_equal(fv_tensor_count(&t), (int64_t)3 << 40);
  assert_int_equal(fv_tensor_count_checked(&t, &n), -1);
  t.dims[1] = 1 << 30, t.dims[2] = 1 << 30, t.dims[3] = 1 << 30;  /* 2^90 */
  assert_int_equal(fv_tensor_count(&t), INT64_MAX);
  assert_int_equal(fv_tensor_count_checked(&t, &n), -1);
  t.dims[0] = -1;  /* unbound times a huge product: still no overflow */
  assert_int_equal(fv_tensor_count(&t), INT64_MAX);
  assert_int_equal(fv_tensor_count_checked(&t, &n), -1);
  fv_tensor u = {.rank = 4, .dims = {1, 1, 65536, 65536}};
  assert_int_equal(fv_tensor_count_checked(&u, &n), 0);
  assert_int_equal(n, FV_MAX_ELEMS);
  u.dims[0] = 2;
  assert_int_equal(fv_tensor_count_checked(&u, &n), -1);
  fv_tensor e = {.rank = 1, .dims = {0}};  /* an empty constant (a Resize roi) is fine */
  assert_int_equal(fv_tensor_count_checked(&e, &n), 0);
  assert_int_equal(n, 0);
}

/* ops.def: the trait columns agree with each other, and the elementwise
 * class is what tiling (row-local) and the planner (in place) read.  Shape
 * inference and tiling used to keep two lists that disagreed: Mod was binary
 * to shape.c but not row-local to tiling.c; Identity, Convert and Sanitize
 * were unary to tiling.c only; Pow was binary to shape.c and unary or binary
 * by its input count to tiling.c.  All of them are elementwise, so all are
 * row-local now; Mod stays refused on activations by shape inference. */
static void test_op_traits(void **state) {
  (void)state;
  for (int op = 0; op < FV_OP_COUNT; op++) {
    const fv_op_traits *t = fv_op_traits_of((fv_op)op);
    assert_non_null(t->onnx_name);
    for (int o = 0; o < op; o++) assert_string_not_equal(t->onnx_name, fv_op_traits_of((fv_op)o)->onnx_name);
    if (t->ew == FV_EW_UNARY || t->ew == FV_EW_COPY) assert_int_equal(t->arity, 1);
    if (t->ew == FV_EW_BINARY) assert_int_equal(t->arity, 2);
    /* every elementwise op is row-local, and only they are row for row */
    assert_int_equal(t->ew != FV_EW_NONE, t->halo == FV_HALO_SAME);
    if (t->flags & FV_OPF_INPLACE) assert_int_not_equal(t->ew, FV_EW_NONE);
    /* a unary kernel exactly for the unary ops (and Pow, unary once its exponent folds) */
    assert_int_equal(t->unary != FV_UNARY_IDENTITY, t->ew == FV_EW_UNARY || op == FV_OP_POW);
    if (t->ew == FV_EW_UNARY) assert_int_equal(t->family, FV_KF_UNARY);
    if (t->s8 == FV_S8R_LUT) assert_int_equal(t->ew, FV_EW_UNARY);
    assert_true(t->cost == 1 || t->cost == 4 || t->cost == 8);
  }
  assert_string_equal(fv_op_name(FV_OP_COUNT), "?");
  assert_int_equal(fv_op_traits_of(FV_OP_COUNT)->ew, FV_EW_NONE);
  /* row-local: every elementwise op on a 4-D activation, Pow with one and two inputs */
  for (int op = 0; op < FV_OP_COUNT; op++) {
    const fv_op_traits *t = fv_op_traits_of((fv_op)op);
    for (int inputs = 1; inputs <= 2; inputs++) {
      fv_graph g;
      syn_begin(&g);
      int x = syn_tensor(&g, "x", 4, 16, 16), b = syn_tensor(&g, "b", 4, 16, 16);
      int in[2] = {x, b};
      int y = syn_node(&g, (fv_op)op, "n", inputs, in);
      g.tensors[y].rank = 4;
      memcpy(g.tensors[y].dims, g.tensors[x].dims, sizeof g.tensors[y].dims);
      const int expect = t->ew != FV_EW_NONE && (inputs == t->arity || op == FV_OP_POW);
      if (expect || t->halo == FV_HALO_NONE)
        if (fv_tile_axis_local(&g, &g.nodes[0], 0) != expect) fail_msg("%s with %d inputs: row-local is not %d", fv_op_name((fv_op)op), inputs, expect);
      fv_graph_free(&g);
    }
  }
  /* shape inference: Mod is shape arithmetic only */
  fv_graph g;
  syn_begin(&g);
  int x = syn_tensor(&g, "x", 4, 16, 16);
  int y = syn2(&g, FV_OP_MOD, "mod", x, x);
  syn_io(&g, &x, 1, &y, 1);
  fv_error err = {0};
  fv_bind bind = {0};
  assert_int_equal(fv_graph_prepare(&g, &bind, &err), FV_ERR_UNSUPPORTED);
  assert_non_null(strstr(err.msg, "only on constants"));
  fv_graph_free(&g);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_tensor_count_bounds),
      cmocka_unit_test(test_op_traits),
      cmocka_unit_test(test_boards),
      cmocka_unit_test(test_random_intervals),
      cmocka_unit_test(test_search_beats_greedy),
      cmocka_unit_test(test_search_bounded),
      cmocka_unit_test(test_inplace),
      cmocka_unit_test(test_state),
      cmocka_unit_test(test_chain_rows),
      cmocka_unit_test(test_chain_shapes), cmocka_unit_test(test_chain_spans_levels),
      cmocka_unit_test(test_zoo_128),
      cmocka_unit_test(test_zoo_720p),
      cmocka_unit_test(test_deepfocus_1024),
      cmocka_unit_test(test_verifier_rejects),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
