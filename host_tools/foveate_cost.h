/* The cost of a foveated frame per ring (docs/foveation.md): the cost model
 * (codegen/board_cost.h, host_tools/latency.h) of the network on the foveal window, and of each ring's
 * network at the size it runs; the atrous ring by an operation count. */
#ifndef FV_HOST_FOVEATE_COST_H
#define FV_HOST_FOVEATE_COST_H

#include <stddef.h>

#include "latency.h"
#include "foveate.h"

typedef struct fv_ring_cost {
  fv_ring_spec spec;
  int w, h;       /* the size it runs at */
  double ms;
  int estimated;  /* 1: not the cost model (the atrous filter) */
} fv_ring_cost;

typedef struct fv_foveated_costs {
  int radius, win_w, win_h;
  double fovea_ms, total_ms;
  int num_rings;
  fv_ring_cost rings[FV_MAX_RINGS];
} fv_foveated_costs;

/* MODEL foveated with o at w x h on board b (precision, qparams, cores as
 * fv_cost_model_build's). */
fv_status fv_foveated_cost(const char *model, const char *precision, const char *qparams, int w, int h, const fv_board *b,
                           int cores, const fv_fovea_opts *o, fv_foveated_costs *out, fv_error *err);
/* One line per ring, then the total against the full frame's full_ms. */
void fv_foveated_cost_print(const fv_foveated_costs *c, double full_ms);

#endif
