/* The board cost model: per board, what its cores sustain (MACs per cycle,
 * vector width, DRAM bandwidth; the table in board_cost.c), and per layer of a
 * prepared graph, MACs and bytes against those rates:
 *   t = max(MACs / (cores x clock x MACs per cycle), bytes / bandwidth)
 * a roofline, so a floor (docs/profiling.md).  host_tools/latency.h loads a
 * model file into it and compares it with traces and budgets. */
#ifndef FV_CODEGEN_BOARD_COST_H
#define FV_CODEGEN_BOARD_COST_H

#include <stdint.h>

#include "boards.h"
#include "ir.h"

/* ---- the constants of a board ------------------------------------------ */

enum { FV_COST_S8, FV_COST_F16, FV_COST_F32, FV_COST_NPREC };

typedef struct fv_cost_consts {
  const char *core;                   /* "Cortex-A78 (SDOT)": what the rates assume */
  double macs_per_cycle[FV_COST_NPREC]; /* per core: conv MACs per cycle, int8/fp16/fp32 */
  int vector_bytes;                   /* SIMD register width: elementwise lanes per cycle = this / element bytes */
  double dram_gbs;                    /* sustained DRAM bandwidth, GB/s (1e9 bytes/s), all cores together */
  int known;                          /* 1: from the table in board_cost.c; 0: derived from the profile's flags */
  double conv_efficiency[FV_COST_NPREC]; /* share of the peak a Conv sustains (fitted on the host by
                                          * bench/cost_check.sh); 0 means 1: the roofline */
} fv_cost_consts;

/* The constants for a board: by name from the table (xr2, a76, a55, a53,
 * armv7, host), else from BOARD_DOTPROD/BOARD_FP16 with Cortex-A defaults. */
void fv_cost_consts_for(const fv_board *b, fv_cost_consts *c);

/* Peak conv rate in GMAC/s: cores x clock x MACs per cycle (cores <= 0: the
 * board's). `prec` is FV_COST_S8/F16/F32; fp16 on a board without fp16
 * arithmetic runs at the fp32 rate. */
double fv_cost_peak_gmacs(const fv_board *b, const fv_cost_consts *c, int prec, int cores);

/* "int8", "fp16", "fp32", "mixed" -> the rate class of fovea profile's %peak
 * column (mixed: int8); -1 for anything else. */
int fv_cost_prec_of_name(const char *precision);

/* ---- a model's cost ----------------------------------------------------- */

typedef struct fv_cost_layer {
  char name[128], op[32];
  int step;                     /* position among the live nodes (= the generated code's step) */
  int prec;                     /* FV_COST_S8/F16/F32: the node's precision */
  int64_t macs, elems;          /* MACs; elements touched (elementwise work) */
  int64_t bytes_in, bytes_out, bytes_w; /* activations read, written; weights read */
  double compute_ms, memory_ms, ms;     /* ms = max(compute_ms, memory_ms) */
} fv_cost_layer;

typedef struct fv_cost_model {
  char model[128], precision[16], board[64];
  int64_t width, height;
  int cores;
  fv_cost_consts consts;
  int num_layers;
  fv_cost_layer *layers;
  double ms, compute_ms, memory_ms;   /* sums over layers (compute/memory: of the layers bound by it) */
  int64_t macs, bytes;
  int compute_bound, memory_bound;    /* layer counts */
} fv_cost_model;

/* Costs the live nodes of g, prepared (shapes bound, precisions set,
 * conversions inserted), on board b with `cores` cores, into m's layers and
 * sums; m's names, size and constants are the caller's. */
fv_status fv_board_cost_graph(const fv_graph *g, const fv_board *b, const fv_cost_consts *c, int cores, fv_cost_model *m,
                              fv_error *err);
void fv_cost_model_free(fv_cost_model *m);

#endif
