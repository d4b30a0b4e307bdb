/* The board cost model (board_cost.h): each board's rates and what a
 * prepared graph costs on one. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "board_cost.h"

/* ---- constants ------------------------------------------------------------------ */

/* Per core and cycle, what the SIMD units can sustain on a 3x3 conv inner loop:
 *   SDOT (ARMv8.2 dotprod) 128-bit: 16 int8 MACs; the A76/A78 issue two per
 *   cycle (32), the A55 one (16).  Without dotprod, SMLAL/VMLAL widening
 *   multiply-accumulates: 8 int8 MACs.  fp16 FMLA 128-bit: 8 lanes (two pipes:
 *   16); fp32 FMLA: 4 lanes (two pipes: 8).  A53 and the ARMv7 cores have no
 *   fp16 arithmetic: fp16 runs at the fp32 rate.  The host (this build machine,
 *   AMD Zen 5): two AVX-512 VNNI vpdpbusd zmm per cycle, 128 int8 MACs, and two
 *   512-bit FMA pipes, 32 fp32 MACs; no fp16 arithmetic.
 * DRAM: sustained CPU bandwidth (about half of the LPDDR peak on the phones),
 * all cores together.  docs/profiling.md states where each number comes from. */
static const struct {
  const char *board;
  fv_cost_consts c;
} table[] = {
    {"xr2", {"Cortex-A78 (2x128-bit NEON, SDOT)", {32, 16, 8}, 16, 25.0, 1, {1, 1, 1}}},
    {"a76", {"Cortex-A76 (2x128-bit NEON, SDOT)", {32, 16, 8}, 16, 12.0, 1, {1, 1, 1}}},
    {"a55", {"Cortex-A55 (1x128-bit SDOT per cycle)", {16, 8, 4}, 16, 8.0, 1, {1, 1, 1}}},
    {"a53", {"Cortex-A53 (no dotprod: SMLAL; no fp16 arithmetic)", {8, 4, 4}, 16, 3.0, 1, {1, 1, 1}}},
    {"armv7", {"Cortex-A15 NEON (VMLAL.S16; no fp16 arithmetic)", {8, 4, 4}, 16, 4.0, 1, {1, 1, 1}}},
    /* host: the peak rates as above; DRAM and the Conv efficiencies fitted to this machine's
     * generated code by bench/cost_check.sh (COST_RECALIBRATE=write; docs/profiling.md) */
    {"host", {"x86-64 Zen 5 AVX-512 (2x vpdpbusd zmm, 2x 512-bit FMA per cycle)", {128, 32, 32}, 64, 23.0, 1, {0.432, 1, 0.222}}},
};

void fv_cost_consts_for(const fv_board *b, fv_cost_consts *c) {
  for (size_t i = 0; i < sizeof table / sizeof table[0]; i++)
    if (!strcmp(b->name, table[i].board)) {
      *c = table[i].c;
      return;
    }
  fv_cost_consts d = {"generic Cortex-A (from the profile's DOTPROD/FP16 flags)", {8, 4, 8}, 16, 10.0, 0, {1, 1, 1}};
  d.macs_per_cycle[FV_COST_S8] = b->dotprod ? 32 : 8;
  d.macs_per_cycle[FV_COST_F16] = b->fp16 ? 16 : 8;
  *c = d;
}

double fv_cost_peak_gmacs(const fv_board *b, const fv_cost_consts *c, int prec, int cores) {
  if (cores <= 0) cores = b->cores;
  if (prec < 0 || prec >= FV_COST_NPREC) prec = FV_COST_F32;
  return (double)cores * (double)b->clock_mhz * 1e-3 * c->macs_per_cycle[prec];
}

int fv_cost_prec_of_name(const char *p) {
  if (!strcmp(p, "int8") || !strcmp(p, "mixed")) return FV_COST_S8;
  if (!strncmp(p, "fp16", 4)) return FV_COST_F16;
  if (!strncmp(p, "fp32", 4)) return FV_COST_F32;
  return -1;
}

/* ---- the model's cost ----------------------------------------------------------- */

static int store_bytes(fv_storage s) { return s == FV_STORE_S8 ? 1 : s == FV_STORE_F16 ? 2 : 4; }

static int prec_of_storage(fv_storage s) { return s == FV_STORE_S8 ? FV_COST_S8 : s == FV_STORE_F16 ? FV_COST_F16 : FV_COST_F32; }

/* Elementwise operations per element: float transcendentals as a short
 * polynomial, int8 through a 256-entry table (one lookup). */
static int ops_per_elem(const fv_node *n) {
  if (n->precision == FV_STORE_S8) return 1;
  const int own = fv_op_traits_of(n->op)->cost;  /* the cost column of ops.def */
  return own > 1 || !n->act_name ? own : fv_op_traits_of(n->act_op)->cost;
}

static int is_constant(const fv_graph *g, int t) { return g->tensors[t].data != NULL; }

/* Bytes of a node's constant operand k: Conv weights in the node's precision,
 * an int8 Conv's bias as int32; other constants in the node's precision. */
static int64_t const_bytes(const fv_graph *g, const fv_node *n, int k) {
  const fv_tensor *t = &g->tensors[n->inputs[k]];
  int64_t count = fv_tensor_count(t);
  if (t->dtype == FV_DTYPE_INT64) return 0;  /* shapes, axes: folded into the code */
  if (n->op == FV_OP_CONV && k == 2) return count * (n->precision == FV_STORE_S8 ? 4 : store_bytes(n->precision));
  return count * store_bytes(n->precision);
}

fv_status fv_board_cost_graph(const fv_graph *g, const fv_board *b, const fv_cost_consts *c, int cores, fv_cost_model *m,
                              fv_error *err) {
  int live = 0;
  for (int i = 0; i < g->num_nodes; i++) live += !g->nodes[i].dead;
  m->layers = calloc((size_t)live + 1, sizeof *m->layers);
  if (!m->layers) return fv_fail(err, FV_ERR_NOMEM, "out of memory");
  double hz = (double)cores * (double)b->clock_mhz * 1e6, bw = c->dram_gbs * 1e9;
  for (int i = 0; i < g->num_nodes; i++) {
    const fv_node *n = &g->nodes[i];
    if (n->dead) continue;
    fv_cost_layer *l = &m->layers[m->num_layers];
    l->step = m->num_layers++;
    snprintf(l->name, sizeof l->name, "%s", n->name);
    snprintf(l->op, sizeof l->op, "%s", fv_op_name(n->op));
    l->prec = prec_of_storage(n->precision);
    int y = n->outputs[0];
    /* a view (Reshape, Identity, ...) whose output shares its input's bytes moves nothing */
    int view = fv_graph_storage(g, y) != y;
    int64_t most = 0;
    for (int k = 0; k < n->num_inputs && !view; k++) {
      int t = n->inputs[k];
      if (t < 0) continue;
      if (is_constant(g, t)) {
        l->bytes_w += const_bytes(g, n, k);
        continue;
      }
      const fv_tensor *ts = &g->tensors[fv_graph_storage(g, t)];
      int64_t cnt = fv_tensor_count(&g->tensors[t]);
      l->bytes_in += cnt * store_bytes(ts->storage);
      most = cnt > most ? cnt : most;
    }
    if (!view) {
      int64_t cnt = fv_tensor_count(&g->tensors[y]);
      l->bytes_out = cnt * store_bytes(g->tensors[y].storage);
      most = cnt > most ? cnt : most;
    }
    l->macs = n->macs;
    l->elems = most;
    double rate;
    if (l->macs > 0) {
      double eff = c->conv_efficiency[l->prec] > 0 ? c->conv_efficiency[l->prec] : 1.0;
      rate = hz * c->macs_per_cycle[l->prec] * eff;
      l->compute_ms = (double)l->macs / rate * 1e3;
    } else if (most > 0) {
      int eb = l->prec == FV_COST_S8 ? 1 : (l->prec == FV_COST_F16 && b->fp16) ? 2 : 4;
      rate = hz * (double)(c->vector_bytes / eb);
      l->compute_ms = (double)most * ops_per_elem(n) / rate * 1e3;
    }
    l->memory_ms = (double)(l->bytes_in + l->bytes_out + l->bytes_w) / bw * 1e3;
    l->ms = l->compute_ms > l->memory_ms ? l->compute_ms : l->memory_ms;
    m->ms += l->ms;
    if (l->ms > 0 && l->compute_ms >= l->memory_ms) m->compute_ms += l->ms, m->compute_bound++;
    else if (l->ms > 0) m->memory_ms += l->ms, m->memory_bound++;
    m->macs += l->macs;
    m->bytes += l->bytes_in + l->bytes_out + l->bytes_w;
  }
  return FV_OK;
}

void fv_cost_model_free(fv_cost_model *m) {
  free(m->layers);
  m->layers = NULL;
  m->num_layers = 0;
}
