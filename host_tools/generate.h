/* fovea compile -o: the compile pipeline (pipeline.h), then C. */
#ifndef FV_HOST_GENERATE_H
#define FV_HOST_GENERATE_H

#include <stdint.h>

#include "pipeline.h"

typedef struct fv_generate_result {
  char board[64];               /* the board profile's name */
  int64_t arena_size, lower_bound, state_size, macs;
  int64_t untiled_arena_size;   /* the same schedule on whole tensors */
  int layers, chains;           /* chains: fused chains run band by band */
} fv_generate_result;

/* Runs the pipeline on o and writes the generated code to o->out_dir. */
fv_status fv_generate(const fv_compile_opts *o, fv_generate_result *r, fv_error *err);

/* c (fv_compile_model of o) emitted into dir as it is (the caller makes it atomic). */
fv_status fv_generate_emit(const fv_compile_opts *o, fv_compiled *c, const char *dir, fv_error *err);

/* Whether dir holds an earlier output of fovea compile, which a new one may replace. */
int fv_generate_earlier_output(const char *dir);
/* An error naming the temporary directory tmp names final instead. */
void fv_generate_name_final(fv_error *err, const char *tmp, const char *final);

/* fovea compile without --plan, o parsed: the code and the summary line. */
int fv_compile_generate(const fv_compile_opts *o);
/* fovea compile --foveated (generate_foveated.c): the paths, the runner, the summary line. */
int fv_compile_generate_foveated(const fv_compile_opts *o);

#endif
