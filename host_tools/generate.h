/* fovea compile's code generation: model -> precision -> plan -> C. */
#ifndef FV_HOST_GENERATE_H
#define FV_HOST_GENERATE_H

#include <stdint.h>

#include "../codegen/boards.h"
#include "commands.h"
#include "model.h"

typedef struct fv_generate_opts {
  const char *model_path;
  fv_run_precision precision;
  const char *precision_name;   /* int8, fp16, fp32, mixed */
  const fv_board *board;        /* NULL: the host */
  const char *board_cflags;
  int64_t width, height;
  const char *out_dir;
  int untiled;                  /* 1: every layer on whole tensors (no fused chains) */
  int band_rows;                /* > 0: force this band height on every chain (tests) */
} fv_generate_opts;

typedef struct fv_generate_result {
  int64_t arena_size, lower_bound, state_size, macs;
  int64_t untiled_arena_size;   /* the same schedule on whole tensors */
  int layers, chains;           /* chains: fused chains run band by band */
} fv_generate_result;

fv_status fv_generate(const fv_generate_opts *o, fv_generate_result *r, fv_error *err);

/* fovea compile without --plan: argument parsing and the summary line. */
int fv_compile_generate(int argc, char **argv);

#endif
