/* fovea compile --foveated CONFIG -o DIR (generate.h): the model compiled at
 * the foveal window's size and at each ring's 1/S, with the geometry of
 * host_tools/foveate.c (the integer reference of `fovea run --gaze`), and the
 * runner that joins them (codegen/emit_foveated.c). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../codegen/emit.h"
#include "foveate.h"
#include "generate.h"
#include "io/atomic_file.h"

static int round_up(int v, int m) { return (v + m - 1) / m * m; }

typedef struct foveated_compile {
  fv_foveated f;                          /* the geometry: f.g prepared at the padded frame */
  fv_compiled paths[1 + FV_MAX_RINGS];    /* the window, then the rings */
  int num_paths;
  int need[4][64];
  const char *state_names[64];
  int state_scale[64];
} foveated_compile;

static int is_state_io(const fv_graph *g, int t) {
  for (int i = 0; i < g->num_states; i++)
    if (g->states[i].input == t || g->states[i].output == t) return 1;
  return 0;
}

/* What generated foveation does not do yet: refused in one line. */
static fv_status check_supported(const foveated_compile *fc, const char *model, fv_error *err) {
  const fv_foveated *f = &fc->f;
  const fv_graph *g = &f->g;
  for (int k = 0; k < f->num_rings; k++)
    if (f->rings[k].spec.kind != FV_RING_NETWORK || strcmp(f->rings[k].spec.model, model))
      return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: ring %d: generated foveation takes `network S` rings only (the same model)",
                     model, k + 1);
  for (int i = 0; i < g->num_inputs; i++)
    if (!is_state_io(g, g->inputs[i]) && !fv_foveated_input_frame_sized(f, i))
      return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: input \"%s\" is not frame-sized: not in generated foveation yet", model,
                     g->tensors[g->inputs[i]].name);
  for (int k = 0; k < g->num_outputs; k++) {
    int64_t d[4];
    const int t = g->outputs[k];
    fv_tensor_dims4(&g->tensors[t], d);
    if (!is_state_io(g, t) && (d[2] != f->pad_h || d[3] != f->pad_w))
      return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: output \"%s\" is not frame-sized: not in generated foveation yet", model,
                     g->tensors[t].name);
  }
  if (g->num_states > 64 || f->align > 64) return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: too many states", model);
  return FV_OK;
}

/* The geometry, as fovea run --gaze --foveated CONFIG computes it. */
static fv_status plan(foveated_compile *fc, const fv_compile_opts *o, fv_error *err) {
  fv_fovea_config cfg;
  fv_status st = fv_fovea_config_read(o->foveated, &cfg, err);
  if (st) return st;
  if (o->fovea_radius) cfg.o.radius = o->fovea_radius;
  st = fv_foveated_plan(&fc->f, o->model_path, (int)o->width, (int)o->height, &cfg.o, err);
  if (!st) st = check_supported(fc, o->model_path, err);
  for (int a = 0; !st && a < 2; a++) st = fv_foveated_need_offsets(&fc->f, a, fc->need[2 * a], fc->need[2 * a + 1], err);
  if (st) return st;
  fv_foveated *f = &fc->f;
  if (f->o.state_refresh == FV_STATE_AUTO) f->o.state_refresh = FV_STATE_REFRESH_FRAMES;  /* ring 1 is the same network */
  for (int i = 0; i < f->g.num_states; i++) {
    const int t = f->g.states[i].input;
    int64_t d[4];
    fv_tensor_dims4(&f->g.tensors[t], d);
    fc->state_names[i] = f->g.tensors[t].name;
    fc->state_scale[i] = d[3] > 0 ? (int)(f->pad_w / d[3]) : 0;
    if (fc->state_scale[i] < 1 || f->pad_w % d[3] || f->pad_h / d[2] != fc->state_scale[i] || f->align % fc->state_scale[i] ||
        f->win_w % fc->state_scale[i] || f->win_h % fc->state_scale[i])
      return fv_fail(err, FV_ERR_ARG, "%s: state \"%s\" is not on the frame's grid", o->model_path, fc->state_names[i]);
  }
  return FV_OK;
}

/* Path k compiled at w x h and emitted into DIR/<name>/. */
static fv_status compile_path(foveated_compile *fc, const fv_compile_opts *o, const char *tmp, const char *name, int w,
                              int h, fv_error *err) {
  fv_compile_opts po = *o;
  po.width = w, po.height = h, po.foveated = NULL, po.fovea_radius = 0;
  char dir[4200];
  snprintf(dir, sizeof dir, "%s/%s", tmp, name);
  fv_compiled *c = &fc->paths[fc->num_paths++];
  fv_status st = fv_compile_model(&po, c, err);
  return st ? st : fv_generate_emit(&po, c, dir, err);
}

static fv_emit_fovea_path path_of(const foveated_compile *fc, int k, const char *name, int scale, int w, int h, int low_w,
                                  int low_h) {
  return (fv_emit_fovea_path){name, &fc->paths[k].model.graph, &fc->paths[k].plan.tiled, scale, w, h, low_w, low_h};
}

static fv_status emit_all(foveated_compile *fc, const fv_compile_opts *o, const char *tmp, fv_error *err) {
  const fv_foveated *f = &fc->f;
  static char names[FV_MAX_RINGS][16];
  fv_status st = compile_path(fc, o, tmp, "window", f->win_w, f->win_h, err);
  for (int k = 0; !st && k < f->num_rings; k++) {
    const fv_ring *r = &f->rings[k];
    snprintf(names[k], sizeof names[k], "ring%d", k + 1);
    st = compile_path(fc, o, tmp, names[k], round_up(r->low_w, r->align), round_up(r->low_h, r->align), err);
  }
  if (st) return st;
  const char *base = strrchr(o->model_path, '/');
  char model_name[128];
  snprintf(model_name, sizeof model_name, "%s", base ? base + 1 : o->model_path);
  if (strrchr(model_name, '.')) *strrchr(model_name, '.') = 0;
  fv_emit_foveated_opts eo = {model_name, o->model_path, o->foveated, o->precision_name, fc->paths[0].board.cflags,
                              f->frame_w, f->frame_h, f->pad_w, f->pad_h, f->align,
                              {f->o.radius, f->o.blend, f->num_rings, {0}}, f->o.state_margin,
                              f->o.state_refresh == FV_STATE_KEEP ? -1 : f->o.state_refresh,
                              {fc->need[0], fc->need[1], fc->need[2], fc->need[3]}, f->g.num_states, fc->state_names,
                              fc->state_scale, path_of(fc, 0, "window", 1, f->win_w, f->win_h, f->win_w, f->win_h), {{0}}};
  for (int k = 0; k < f->num_rings; k++) {
    const fv_ring *r = &f->rings[k];
    eo.rings.outer[k] = r->spec.outer;
    eo.ring[k] = path_of(fc, k + 1, names[k], r->spec.scale, round_up(r->low_w, r->align), round_up(r->low_h, r->align),
                         r->low_w, r->low_h);
  }
  return fv_emit_foveated(&eo, tmp, err);
}

static fv_status generate(foveated_compile *fc, const fv_compile_opts *o, fv_error *err) {
  fv_status st = plan(fc, o, err);
  if (st) return st;
  fv_atomic_dir d;
  st = fv_atomic_dir_open(&d, o->out_dir, fv_generate_earlier_output, err);
  if (st) return st;
  st = emit_all(fc, o, d.tmp_path, err);
  if (st) fv_generate_name_final(err, d.tmp_path, d.path), fv_atomic_dir_abort(&d);
  else st = fv_atomic_dir_commit(&d, err);
  return st;
}

int fv_compile_generate_foveated(const fv_compile_opts *o) {
  fv_error err = {0};
  foveated_compile *fc = calloc(1, sizeof *fc);
  if (!fc) return fprintf(stderr, "fovea compile: out of memory\n"), 1;
  fv_status st = generate(fc, o, &err);
  if (st) fprintf(stderr, "fovea compile: %s\n", err.msg);
  else {
    const fv_foveated *f = &fc->f;
    printf("%s: %s %s foveated at %dx%d: window %dx%d (disc %d px, blend %d)", o->out_dir, o->model_path, o->precision_name,
           f->frame_w, f->frame_h, f->win_w, f->win_h, f->o.radius, f->o.blend);
    for (int k = 0; k < f->num_rings; k++)
      printf(", ring %d 1/%d at %dx%d", k + 1, f->rings[k].spec.scale, round_up(f->rings[k].low_w, f->rings[k].align),
             round_up(f->rings[k].low_h, f->rings[k].align));
    printf("; state %s\n", !f->g.num_states ? "none" : f->o.state_refresh == FV_STATE_KEEP ? "kept" : "refreshed from ring 1");
  }
  for (int k = 0; k < fc->num_paths; k++) fv_compiled_free(&fc->paths[k]);
  fv_foveated_free(&fc->f);
  free(fc);
  return st ? 1 : 0;
}
