/* Memory planning: every activation of the schedule gets bytes in one scratch
 * arena, the recurrent state gets a persistent region, and tensors whose
 * lifetimes overlap never share bytes (docs/memory-planning.md).
 *
 *   liveness    a tensor is live from its producer's step to its last
 *               consumer's step, graph inputs from step 0, graph outputs to
 *               the last step; with a tile plan, whole tensors a chain reads
 *               or writes stay live over the chain's span, and the chain's
 *               intermediates become band buffers live between their producer
 *               and last consumer inside the chain
 *   in place    an elementwise node may write its output over an input whose
 *               last use it is, of the same bytes and not broadcast: the two
 *               buffers share an offset (inplace_of)
 *   state       state inputs and outputs live in the state region, one slot
 *               per pair; the output is written into the slot when the input
 *               is dead by then (or, with bands, through a small hold buffer
 *               of the rows later bands still read), else it is planned in
 *               the arena and copied into the slot after the last step
 *   placement   several greedy orders, then hill climbing over the order;
 *               the smallest arena wins
 */
#ifndef FV_CODEGEN_PLANNER_H
#define FV_CODEGEN_PLANNER_H

#include <stdint.h>

#include "boards.h"
#include "ir.h"
#include "tiling.h"

#define FV_PLAN_ALIGN 64

/* ---- placement of intervals into one arena ----------------------------- */

typedef enum fv_strategy {
  FV_STRATEGY_GREEDY_SIZE,      /* largest first, each at the lowest gap (TFLM) */
  FV_STRATEGY_GREEDY_BREADTH,   /* steps by live bytes, their buffers by size (arXiv 2001.03288) */
  FV_STRATEGY_GREEDY_CONFLICTS, /* most overlapping buffers first (TVM USMP greedy_by_conflicts) */
  FV_STRATEGY_FIRST_USE,        /* by first use, then size (a linear-scan allocator) */
  FV_STRATEGY_SEARCH,           /* hill climbing with restarts over the order, from the best greedy */
  FV_STRATEGY_COUNT
} fv_strategy;

const char *fv_strategy_name(fv_strategy s);

typedef struct fv_arena_item {
  int first, last;   /* live steps, inclusive */
  int64_t size;      /* bytes; placement rounds it up to the alignment */
  int64_t offset;    /* output */
} fv_arena_item;

typedef struct fv_search_opts {
  uint64_t seed;     /* 0: a fixed default, so plans are reproducible */
  int max_evals;     /* placements the search may try; 0: 4000; < 0: no search */
  int64_t max_work;  /* cap on evals x items: big graphs stop early, by a count, not a clock
                        (a clock made plans depend on the machine's load); 0: 500000 */
} fv_search_opts;

typedef struct fv_arena_result {
  int64_t size[FV_STRATEGY_COUNT]; /* arena bytes per strategy, -1 when not run */
  int64_t lower_bound;             /* max over steps of the live (aligned) bytes */
  fv_strategy best;
  int evals;                       /* placements the search tried */
  double ms;                       /* time the whole placement took */
} fv_arena_result;

/* Places items so that any two with overlapping [first, last] get disjoint
 * bytes, every offset a multiple of align: runs the strategies in mask (bit
 * 1 << fv_strategy; 0: all), keeps the smallest (offsets written to items;
 * ties go to the earlier strategy). */
fv_status fv_arena_plan(fv_arena_item *items, int n, int64_t align, unsigned mask, const fv_search_opts *o,
                        fv_arena_result *r, fv_error *err);
int64_t fv_arena_lower_bound(const fv_arena_item *items, int n, int64_t align);

/* ---- a graph's memory plan --------------------------------------------- */

typedef enum fv_region {
  FV_REGION_ARENA, /* scratch, reused every frame */
  FV_REGION_STATE, /* recurrent state, persists across frames */
  FV_REGION_IO     /* a caller buffer (fv_mem_opts.io_caller): offset 0 of its own buffer */
} fv_region;

typedef enum fv_buf_kind {
  FV_BUF_TENSOR,   /* a whole tensor */
  FV_BUF_BAND,     /* a chain's band buffer: `rows` rows of the tensor */
  FV_BUF_HOLD      /* rows of a state output held back until later bands have read the input */
} fv_buf_kind;

typedef struct fv_mem_buf {
  int tensor;
  fv_buf_kind kind;
  fv_region region;
  int first, last;   /* live steps, inclusive (state buffers: the whole frame) */
  int64_t bytes;     /* what it holds */
  int64_t offset;    /* in its region */
  int inplace_of;    /* buffer whose bytes this one takes over at step `first`, or -1 */
  int chain, rows;   /* BAND, HOLD: the chain and the rows held; else -1 and 0 */
  int state_copy;    /* a state output planned in the arena: copied into its slot after the last step */
  int hold;          /* a state output written into its slot through this HOLD buffer, or -1 */
} fv_mem_buf;

typedef struct fv_mem_plan {
  int num_steps, *steps;  /* the schedule: node indices */
  int *node_step;         /* per node: position in steps, or -1 */
  int num_bufs;
  fv_mem_buf *bufs;
  int *tensor_buf;        /* per tensor: its whole-tensor buffer, or -1 */
  int *tensor_band;       /* per tensor: its band buffer, or -1 */
  int *elem_size;         /* per tensor: bytes per element as planned (a copy) */
  int64_t align;
  int64_t arena_size, lower_bound; /* bytes; lower bound = max live bytes at a step */
  int64_t state_size, io_size;     /* state region; caller buffers summed */
  int64_t *live;          /* per step: arena bytes live (aligned, in-place pairs once) */
  fv_arena_result result;
  int tiled;              /* planned with band buffers */
} fv_mem_plan;

typedef struct fv_mem_opts {
  const int *elem_size;   /* bytes per element, per tensor (required; fv_plan_elem_sizes) */
  int64_t align;          /* 0: FV_PLAN_ALIGN */
  int io_caller;          /* graph inputs/outputs in caller buffers, not the arena */
  const fv_tile_plan *tiles; /* band buffers for chain intermediates; NULL: whole tensors */
  const int *order;       /* schedule (node indices); NULL: the tile plan's, else array order */
  int num_order;
  unsigned strategies;    /* mask of 1 << fv_strategy; 0: all */
  fv_search_opts search;
} fv_mem_opts;

/* Element sizes for a uniform precision (1 int8, 2 fp16, 4 fp32): every
 * activation act_bytes, except graph inputs and outputs that are not
 * recurrent state, which cross the model interface as float32 (4). */
void fv_plan_elem_sizes(const fv_graph *g, int act_bytes, int *elem_size);
/* Element sizes from each tensor's storage (fv_graph_set_precision, then
 * fv_graph_insert_conversions so every change of precision is a buffer of its
 * own): f32 4, f16 2, s8 1. */
void fv_plan_elem_sizes_from_storage(const fv_graph *g, int *elem_size);

fv_status fv_mem_plan_build(const fv_graph *g, const fv_mem_opts *o, fv_mem_plan *p, fv_error *err);

/* Checks a plan against the graph, not against the plan's own bookkeeping:
 * the schedule is a topological order of the live nodes; each buffer's live
 * range covers every use recomputed from the graph (and the tile plan the
 * plan was built with, or NULL); no two buffers of a region share bytes while
 * both are live, except in-place pairs whose node may legally overwrite that
 * input; offsets aligned; everything inside its region. */
fv_status fv_mem_plan_verify(const fv_graph *g, const fv_tile_plan *tiles, const fv_mem_plan *p, fv_error *err);

void fv_mem_plan_free(fv_mem_plan *p);

/* Whether node n may write its output over its input k (elementwise, same
 * element count and size as the output; the caller checks liveness). */
int fv_plan_inplace_ok(const fv_graph *g, const int *elem_size, const fv_node *n, int k);

/* ---- everything the code generator needs, in one call ------------------ */

typedef struct fv_plan_config {
  int act_bytes;          /* 1 int8, 2 fp16, 4 fp32 (0: mixed, elem_size required) */
  const int *elem_size;   /* per tensor; NULL: fv_plan_elem_sizes(act_bytes) */
  const fv_board *board;  /* tiling budget from its L2; NULL: no tiling */
  int io_caller;
  int band_rows;          /* > 0: force the band height of every chain */
  double max_recompute;   /* 0: FV_TILE_MAX_RECOMPUTE */
  fv_search_opts search;
  /* NULL, or whether the code generator can run a node in a band
   * (fv_tile_opts.can_band) */
  int (*can_band)(const fv_graph *g, int node, const fv_board *board);
} fv_plan_config;

typedef struct fv_model_plan {
  int *elem_size;         /* per tensor, owned */
  fv_tile_plan tiles;     /* the schedule and the chains (none without a board) */
  fv_mem_plan untiled;    /* whole tensors, the same schedule */
  fv_mem_plan tiled;      /* band buffers: the plan to generate code from */
  int64_t *chain_peak_untiled, *chain_peak_tiled; /* per chain: max live arena bytes over its steps */
} fv_model_plan;

/* Tile plan, then both memory plans, each checked by fv_mem_plan_verify. */
fv_status fv_plan_model(const fv_graph *g, const fv_plan_config *c, fv_model_plan *mp, fv_error *err);
void fv_model_plan_free(fv_model_plan *mp);

#endif
