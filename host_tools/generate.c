#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../codegen/emit.h"
#include "../codegen/lower_s8.h"
#include "../codegen/planner.h"
#include "generate.h"

fv_status fv_generate(const fv_generate_opts *o, fv_generate_result *r, fv_error *err) {
  fv_host_model m;
  fv_status st = fv_host_model_load(&m, o->model_path, err);
  if (st) return st;
  fv_bind bind = {.height = o->height, .width = o->width};
  fv_graph *g = &m.graph;
  st = fv_host_model_prepare_as(&m, &bind, &o->precision, err);
  if (!st) st = fv_graph_insert_conversions(g, err);
  int *elem = st ? NULL : malloc(((size_t)g->num_tensors + 1) * sizeof *elem);
  if (!st && !elem) st = fv_fail(err, FV_ERR_NOMEM, "out of memory");
  /* int8 tensors take a byte; fp32 and fp16 (binary16 values) are stored as float */
  for (int t = 0; !st && t < g->num_tensors; t++) elem[t] = g->tensors[t].storage == FV_STORE_S8 ? 1 : 4;
  fv_model_plan mp;
  int planned = 0;
  if (!st) {
    fv_plan_config cfg = {.act_bytes = 1, .elem_size = elem, .board = NULL};
    st = fv_plan_model(g, &cfg, &mp, err);
    planned = !st;
  }
  if (!st) {
    const char *base = strrchr(o->model_path, '/');
    char name[128];
    snprintf(name, sizeof name, "%s", base ? base + 1 : o->model_path);
    char *dot = strrchr(name, '.');
    if (dot) *dot = 0;
    fv_emit_opts eo = {name, o->model_path, o->precision_name, o->board, o->board_cflags};
    st = fv_emit(g, &mp.untiled, &eo, o->out_dir, err);
  }
  if (!st && r) {
    memset(r, 0, sizeof *r);
    r->arena_size = mp.untiled.arena_size;
    r->lower_bound = mp.untiled.lower_bound;
    r->state_size = mp.untiled.state_size;
    r->layers = mp.untiled.num_steps;
    for (int n = 0; n < g->num_nodes; n++) r->macs += g->nodes[n].dead ? 0 : g->nodes[n].macs;
  }
  if (planned) fv_model_plan_free(&mp);
  free(elem);
  fv_host_model_free(&m);
  return st;
}
