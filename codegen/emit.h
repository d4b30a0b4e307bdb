/* The C emitter: a prepared, precision-assigned, lowered graph and its memory
 * plan become a directory of plain C that a board's build compiles with
 * nothing else (docs/codegen.md). */
#ifndef FV_CODEGEN_EMIT_H
#define FV_CODEGEN_EMIT_H

#include "boards.h"
#include "ir.h"
#include "planner.h"
#include "../runtime/platform/foveation.h"

typedef struct fv_emit_opts {
  const char *model_name;      /* C identifier prefix and fv_model.name */
  const char *source;          /* the ONNX file, for the header comment */
  const char *precision;       /* "int8", "fp16", "fp32", "mixed" */
  const fv_board *board;
  const char *board_cflags;    /* BOARD_CFLAGS of the board profile */
  const fv_tile_plan *tiles;   /* the chains plan was made with, run band by band; NULL: none */
  /* A frame smaller than the graph's size (not a multiple of its size multiple):
   * the graph runs at frame->w x h, the public dims of frame-sized inputs and
   * outputs are frame->frame_w x frame_h, edge-padded in and cropped out.  NULL:
   * the frame is the graph's size (and no padding code is emitted). */
  const fv_window *frame;
  /* 1: chains with a blur-reach gate skip the bands where it is all zero
   * (fovea compile --skip-unblurred, emit_skip.c); 0: no skipping code */
  int skip_unblurred;
} fv_emit_opts;

/* Writes DIR/model.c, model.h, weights.c, weights.h, model_run.c, Makefile and
 * DIR/fovea/ (the runtime sources the model uses). */
fv_status fv_emit(const fv_graph *g, const fv_mem_plan *plan, const fv_emit_opts *o, const char *dir, fv_error *err);

/* A foveated compile (docs/foveation.md): each path is a plain fv_emit of the
 * model at its size into DIR/<name>/; fv_emit_foveated writes what joins them:
 * DIR/foveated.c (the fv_fovea_plan of runtime/platform/foveation.h), the
 * Makefile of foveated_run, and the runtime it adds (DIR/fovea/). */
typedef struct fv_emit_fovea_path {
  const char *name;             /* "window", "ring1", ...: its directory, and fv_fovea_<name> */
  const fv_graph *g;            /* as emitted: its state tensors' storage and place */
  const fv_mem_plan *plan;
  int scale, w, h, low_w, low_h;
} fv_emit_fovea_path;

typedef struct fv_emit_foveated_opts {
  const char *model_name, *source, *config, *precision, *board_cflags;
  int frame_w, frame_h, pad_w, pad_h, align;
  fv_fovea_rings rings;
  int state_margin, state_refresh;
  const int *need[4];           /* x lo, x hi, y lo, y hi: align entries each (fv_fovea_axis) */
  int num_states;
  const char *const *state_names;  /* the state inputs, in the order of the plan */
  const int *state_scale;
  fv_emit_fovea_path window;
  fv_emit_fovea_path ring[FV_FOVEA_MAX_RINGS];  /* rings.num_rings */
} fv_emit_foveated_opts;

fv_status fv_emit_foveated(const fv_emit_foveated_opts *o, const char *dir, fv_error *err);

/* Whether the emitter can run node `node` inside a band of a fused chain for
 * this board (fv_plan_config.can_band). */
int fv_emit_can_band(const fv_graph *g, int node, const fv_board *board);

/* How many chains of tp can skip bands whose blur-reach gate is all zero
 * (emit_skip.c): fovea compile --skip-unblurred refuses a model with none. */
int fv_skip_count_chains(const fv_graph *g, const fv_tile_plan *tp);

#endif
