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
  /* int8 tensors take a byte, fp16 two (binary16 bit patterns), fp32 four */
  if (!st) fv_plan_elem_sizes_from_storage(g, elem);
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

static const char *generate_usage =
    "usage: fovea compile MODEL.onnx --precision int8|fp16|fp32|mixed [--qparams Q.fvq] [--board BOARD]\n"
    "                     [--size WxH] -o DIR\n"
    "  Writes DIR/: model.c and model.h (the fv_model of include/fovea/model.h), weights.c (aligned\n"
    "  const arrays), the runtime kernels the model calls (DIR/fovea/), model_run.c (a runner with\n"
    "  the I/O of fovea run) and a Makefile honouring CROSS_COMPILE: `make -C DIR`.\n"
    "  --precision P  as fovea run; int8 and mixed need --qparams from fovea calibrate\n"
    "  --board B      board profile boards/B.mk (default host): compiler flags in the Makefile\n"
    "  --size WxH     frame size the code is generated for (default 1280x720)\n";

int fv_compile_generate(int argc, char **argv) {
  fv_generate_opts o = {.precision_name = "int8", .width = 1280, .height = 720};
  const char *board_name = "host", *qparams = NULL;
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i];
    int v = i + 1 < argc;
    if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
      fputs(generate_usage, stdout);
      return 0;
    } else if (!strcmp(a, "--precision") && v) o.precision_name = argv[++i];
    else if (!strcmp(a, "--qparams") && v) qparams = argv[++i];
    else if (!strcmp(a, "--board") && v) board_name = argv[++i];
    else if (!strcmp(a, "-o") && v) o.out_dir = argv[++i];
    else if (!strcmp(a, "--size") && v) {
      if (fv_parse_size(argv[++i], &o.width, &o.height)) {
        fprintf(stderr, "fovea compile: --size %s: expected WxH, e.g. 1280x720\n", argv[i]);
        return 2;
      }
    } else if (a[0] != '-' && !o.model_path) o.model_path = a;
    else {
      fprintf(stderr, "fovea compile: unexpected argument '%s'\n%s", a, generate_usage);
      return 2;
    }
  }
  if (!o.model_path || !o.out_dir) {
    fputs(generate_usage, stderr);
    return 2;
  }
  if (fv_parse_precision(o.precision_name, &o.precision) || o.precision.acc != FV_PRECISION_FP32) {
    fprintf(stderr, "fovea compile: --precision %s (int8, fp16, fp32, mixed)\n", o.precision_name);
    return 2;
  }
  o.precision.qparams = qparams;
  fv_error err = {0};
  fv_board board;
  if (fv_board_load(board_name, &board, &err)) {
    fprintf(stderr, "fovea compile: %s\n", err.msg);
    return 1;
  }
  o.board = &board;
  o.board_cflags = board.cflags;
  fv_generate_result r;
  if (fv_generate(&o, &r, &err)) {
    fprintf(stderr, "fovea compile: %s\n", err.msg);
    return 1;
  }
  printf("%s: %s %s for %s at %lldx%lld: %d layers, %.3f GMAC/frame, arena %lld bytes (lower bound %lld, %.3fx), "
         "state %lld bytes\n", o.out_dir, o.model_path, o.precision_name, board.name, (long long)o.width, (long long)o.height,
         r.layers, (double)r.macs * 1e-9, (long long)r.arena_size, (long long)r.lower_bound,
         r.lower_bound ? (double)r.arena_size / (double)r.lower_bound : 1.0, (long long)r.state_size);
  return 0;
}
