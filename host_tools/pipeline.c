/* The one compile pipeline (pipeline.h): its options, their defaults, the
 * parser of fovea compile's flags, and the stages up to the plan. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../codegen/emit.h"
#include "../codegen/lower_s8.h"
#include "commands.h"
#include "pipeline.h"

static const char *compile_usage =
    "usage: fovea compile MODEL.onnx --precision int8|fp16|fp32|mixed [--qparams Q.fvq] [--board BOARD]\n"
    "                     [--size WxH] [--untiled] [--band-rows N] [--skip-unblurred] -o DIR\n"
    "       fovea compile MODEL.onnx --plan [--precision int8|fp16|fp32] [--board BOARD] [--size WxH]\n"
    "                     [--untiled] [--band-rows N] [--io arena|caller]\n"
    "  -o DIR: writes DIR/: model.c and model.h (the fv_model of include/fovea/model.h), weights.c\n"
    "  (aligned const arrays), the runtime kernels the model calls (DIR/fovea/), model_run.c (a runner\n"
    "  with the I/O of fovea run) and a Makefile honouring CROSS_COMPILE: `make -C DIR`.\n"
    "  DIR is replaced whole, atomically, and must be new, empty or an earlier output of fovea compile.\n"
    "  --plan: prints the schedule, the arena map and the tile plan of the same pipeline instead.\n"
    "  Both take the same flags with the same defaults:\n"
    "  --precision P   int8 (default), fp16, fp32 or mixed, assigned as fovea run assigns it: the input\n"
    "                  and output stages stay float32, each change of precision is a Convert buffer;\n"
    "                  -o with int8 and mixed needs --qparams from fovea calibrate (--plan plans int8\n"
    "                  before lowering and needs none; it takes no mixed)\n"
    "  --board B       board profile boards/B.mk (default host, the machine fovea runs on, so that\n"
    "                  `make -C DIR` builds and runs here; name a cross target: --board xr2): the\n"
    "                  compiler flags of the Makefile, and the caches the bands are sized to (the\n"
    "                  band working set targets half the L2)\n"
    "  --size WxH      frame size the code is generated for (default 1280x720)\n"
    "  --untiled       run every layer on whole tensors (default: chains of row-local layers fused\n"
    "                  over row bands sized to the board's caches, as --plan shows)\n"
    "  --band-rows N   force bands of N rows on every chain (testing tile plans)\n"
    "  --skip-unblurred  (-o) a band of a chain that ends in Relu(x + y * gate), gate a Clip from 0\n"
    "                  (DeepFocus's blur-reach gate), runs only the gate and that tail where the gate\n"
    "                  is zero over its rows: the same bits, cost following the defocused area\n"
    "                  (docs/foveation.md); refused for a model or untiled compile with no such chain\n"
    "  --io caller     (--plan) graph inputs and outputs stay in the caller's buffers, read and written\n"
    "                  in place, each input's clamp a fovea.Sanitize layer\n"
    "  --io arena      (--plan) they are copied into the arena (a what-if)\n"
    "                  (default: as the generated code does it: the caller's buffers unless the frame\n"
    "                  is padded or an output is converted on the way out)\n"
    "  --foveated CONFIG  (-o) a foveated entry instead (docs/foveation.md): the model at the foveal\n"
    "                  window's size (DIR/window/) and at each ring's 1/S (DIR/ring1/ ...), and\n"
    "                  foveated_run, which takes the gaze per frame and composites them as fovea run\n"
    "                  --gaze --foveated CONFIG does, bit for bit (network rings of the same model only)\n"
    "  --fovea-radius PX  (with --foveated) the disc's radius instead of the config's\n";

void fv_compile_opts_default(fv_compile_opts *o) {
  memset(o, 0, sizeof *o);
  o->precision_name = "int8";
  o->board_name = FV_COMPILE_DEFAULT_BOARD;
  o->width = 1280, o->height = 720;
  o->io = FV_IO_AUTO;
}

static int bad(const char *msg, const char *flag, const char *value) {
  fprintf(stderr, "fovea compile: %s%s%s: %s\n", flag, value ? " " : "", value ? value : "", msg);
  return 2;
}

/* The flags -o and --plan do not share, and the precision, once all are read. */
static int check_mode(fv_compile_opts *o, const char *qparams) {
  if (o->plan && o->out_dir) return bad("--plan prints the plan and writes no code", "-o", o->out_dir);
  if (!o->plan && o->io != FV_IO_AUTO) return bad("only with --plan (the generated code decides)", "--io", NULL);
  if (o->plan && o->foveated) return bad("a foveated compile writes code (-o)", "--foveated", o->foveated);
  if (o->fovea_radius && !o->foveated) return bad("only with --foveated CONFIG", "--fovea-radius", NULL);
  if (o->skip_unblurred && (o->plan || o->foveated))
    return bad("only for a plain compile with -o (not --plan or --foveated)", "--skip-unblurred", NULL);
  if (fv_parse_precision(o->precision_name, &o->precision) || o->precision.acc != FV_PRECISION_FP32)
    return bad("expected int8, fp16, fp32 or mixed", "--precision", o->precision_name);
  if (o->plan && o->precision.mode == FV_MODE_MIXED)
    return bad("--plan plans int8, fp16 or fp32", "--precision", o->precision_name);
  o->precision.qparams = qparams;
  return 0;
}

int fv_compile_parse_args(int argc, char **argv, fv_compile_opts *o) {
  fv_compile_opts_default(o);
  const char *qparams = NULL;
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
    if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
      fputs(compile_usage, stdout);
      return 1;
    }
    if (!strcmp(a, "--plan")) o->plan = 1;
    else if (!strcmp(a, "--untiled")) o->untiled = 1;
    else if (!strcmp(a, "--skip-unblurred")) o->skip_unblurred = 1;
    else if (a[0] != '-' && !o->model_path) o->model_path = a;
    else if (!v || a[0] != '-') {
      fprintf(stderr, "fovea compile: unexpected argument '%s'\n%s", a, compile_usage);
      return 2;
    } else if (!strcmp(a, "--precision")) o->precision_name = argv[++i];
    else if (!strcmp(a, "--qparams")) qparams = argv[++i];
    else if (!strcmp(a, "--board")) o->board_name = argv[++i];
    else if (!strcmp(a, "-o")) o->out_dir = argv[++i];
    else if (!strcmp(a, "--band-rows")) {
      if (fv_int_flag("compile", a, argv[++i], 1, FV_COMPILE_MAX_BAND_ROWS, "a row count", &o->band_rows)) return 2;
    } else if (!strcmp(a, "--size")) {
      if (fv_parse_size(argv[++i], &o->width, &o->height)) return bad("expected WxH, e.g. 1280x720", a, v);
    } else if (!strcmp(a, "--foveated")) o->foveated = argv[++i];
    else if (!strcmp(a, "--fovea-radius")) {
      if (fv_int_flag("compile", a, argv[++i], 1, 1 << 16, "a radius in pixels", &o->fovea_radius)) return 2;
    } else if (!strcmp(a, "--io")) {
      if (strcmp(v, "arena") && strcmp(v, "caller")) return bad("expected arena or caller", a, v);
      o->io = !strcmp(argv[++i], "caller") ? FV_IO_CALLER : FV_IO_ARENA;
    } else {
      fprintf(stderr, "fovea compile: unexpected argument '%s'\n%s", a, compile_usage);
      return 2;
    }
  }
  if (!o->model_path || (!o->plan && !o->out_dir)) {
    fputs(compile_usage, stderr);
    return 2;
  }
  return check_mode(o, qparams);
}

/* operators the interpreters run but the generator has no layer call for yet (ops.def HOST) */
static fv_status refuse_host_ops(const char *path, const fv_graph *g, fv_error *err) {
  for (int i = 0; i < g->num_nodes; i++)
    if (!g->nodes[i].dead && fv_op_traits_of(g->nodes[i].op)->flags & FV_OPF_HOST)
      return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: node \"%s\" (%s): not in generated code yet (fovea run only)", path,
                     g->nodes[i].name, fv_op_name(g->nodes[i].op));
  return FV_OK;
}

/* The caller's input and output buffers are read and written in place when
 * the outputs are float32 (else they are converted on the way out); a padded
 * frame is gathered into the arena and cropped out of it. */
static int io_in_caller_buffers(const fv_host_model *m) {
  const fv_graph *g = &m->graph;
  int io_caller = !m->padded;
  for (int i = 0; i < g->num_outputs; i++) {
    int state = 0;
    for (int k = 0; k < g->num_states; k++) state |= g->states[k].output == g->outputs[i];
    io_caller &= state || g->tensors[fv_graph_storage(g, g->outputs[i])].storage == FV_STORE_F32;
  }
  return io_caller;
}

fv_status fv_compile_model(const fv_compile_opts *o, fv_compiled *c, fv_error *err) {
  memset(c, 0, sizeof *c);
  fv_status st = fv_board_load(o->board_name, &c->board, err);
  if (!st) st = fv_host_model_load(&c->model, o->model_path, err);
  if (st) return st;
  c->loaded = 1;
  fv_graph *g = &c->model.graph;
  fv_bind bind = {.height = o->height, .width = o->width};
  /* --plan plans int8 before lowering: it needs no ranges (the arena is the same) */
  st = fv_host_model_shape(&c->model, &bind, &o->precision, NULL, !o->plan, err);
  if (!st && !o->plan) st = refuse_host_ops(o->model_path, g, err);
  if (!st) st = fv_graph_insert_conversions(g, err);
  if (!st && o->io != FV_IO_ARENA) st = fv_graph_insert_input_sanitize(g, err);
  if (st) return st;
  const fv_precision_mode mode = o->precision.mode;
  fv_plan_config *cfg = &c->cfg;
  cfg->act_bytes = mode == FV_MODE_INT8 ? 1 : mode == FV_MODE_FP16 ? 2 : mode == FV_MODE_FP32 ? 4 : 0;
  cfg->io_caller = o->io == FV_IO_AUTO ? io_in_caller_buffers(&c->model) : o->io == FV_IO_CALLER;
  if (!(c->elem = malloc(((size_t)g->num_tensors + 1) * sizeof *c->elem))) return fv_fail(err, FV_ERR_NOMEM, "out of memory");
  /* int8 tensors take a byte, fp16 two (binary16 bit patterns), fp32 four */
  fv_plan_elem_sizes_from_storage(g, c->elem);
  cfg->elem_size = c->elem;
  /* the board's caches size the bands of fused chains (tiling.h) */
  cfg->board = o->untiled ? NULL : &c->board;
  cfg->band_rows = o->band_rows;
  cfg->can_band = fv_emit_can_band;
  st = fv_plan_model(g, cfg, &c->plan, err);
  c->planned = !st;
  return st;
}

void fv_compiled_free(fv_compiled *c) {
  if (c->planned) fv_model_plan_free(&c->plan);
  free(c->elem);
  if (c->loaded) fv_host_model_free(&c->model);
  memset(c, 0, sizeof *c);
}
