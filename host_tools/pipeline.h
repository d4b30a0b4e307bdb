/* The one compile pipeline: fovea compile -o (host_tools/generate.c), fovea
 * compile --plan (host_tools/cmd_compile.c) and, through its graph stage
 * fv_host_model_shape, the interpreters' model loading (host_tools/model.c).
 *
 *   import -> shape (padded) -> precision -> int8 lowering -> Convert and
 *   Sanitize layers -> element sizes -> schedule, memory and tile plan
 *
 * then emit (-o) or report (--plan).  One options struct, one set of defaults
 * (fv_compile_opts_default), one parser of the compile flags. */
#ifndef FV_HOST_PIPELINE_H
#define FV_HOST_PIPELINE_H

#include <stdint.h>

#include "../codegen/boards.h"
#include "../codegen/planner.h"
#include "model.h"

/* The board a compile targets when --board is not given: the machine fovea
 * runs on (boards/host.mk), so that `fovea compile M -o D && make -C D` builds
 * and runs here, and --plan without --board reports the code that compile
 * without --board writes.  Cross targets are named: --board xr2. */
#define FV_COMPILE_DEFAULT_BOARD "host"
/* --band-rows: at most the tallest frame --size takes (fv_parse_size). */
#define FV_COMPILE_MAX_BAND_ROWS (1 << 16)

typedef enum { FV_IO_AUTO, FV_IO_CALLER, FV_IO_ARENA } fv_compile_io;

typedef struct fv_compile_opts {
  const char *model_path;
  const char *out_dir;          /* -o DIR: generate code there */
  int plan;                     /* --plan: print the plan instead */
  const char *precision_name;   /* int8 (default), fp16, fp32, mixed */
  fv_run_precision precision;   /* parsed from it, with --qparams */
  const char *board_name;       /* FV_COMPILE_DEFAULT_BOARD */
  int64_t width, height;        /* 1280x720 */
  int untiled;                  /* 1: every layer on whole tensors (no fused chains) */
  int band_rows;                /* > 0: force this band height on every chain (tests) */
  fv_compile_io io;             /* --plan --io; AUTO: as the generated code does it */
  const char *foveated;         /* --foveated CONFIG: the foveated entry (host_tools/generate_foveated.c) */
  int fovea_radius;             /* --fovea-radius PX: > 0 overrides the config's disc */
  int skip_unblurred;           /* --skip-unblurred: bands whose blur-reach gate is zero are skipped */
} fv_compile_opts;

void fv_compile_opts_default(fv_compile_opts *o);

/* Parses fovea compile's argv (from "compile" on) into o, defaults first:
 * 0 go on, 1 --help printed (exit 0), 2 a one-line error naming the flag
 * was printed (exit 2). */
int fv_compile_parse_args(int argc, char **argv, fv_compile_opts *o);

/* A model through the pipeline up to its plan; no interpreter is set up. */
typedef struct fv_compiled {
  fv_board board;
  fv_host_model model;
  fv_plan_config cfg;   /* cfg.board: NULL untiled */
  int *elem;            /* bytes per element, per tensor */
  fv_model_plan plan;
  int loaded, planned;
} fv_compiled;

fv_status fv_compile_model(const fv_compile_opts *o, fv_compiled *c, fv_error *err);
void fv_compiled_free(fv_compiled *c);

#endif
