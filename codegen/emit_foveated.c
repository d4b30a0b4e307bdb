/* The files that join the paths of a foveated compile (emit.h): foveated.c,
 * the Makefile of foveated_run, and the runtime sources it adds. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "emit.h"
#include "emit_internal.h"

static void print_ints(FILE *c, const char *name, const int *v, int n) {
  fprintf(c, "static const int %s[%d] = {", name, n);
  for (int i = 0; i < n; i++) fprintf(c, "%s%d", i ? ", " : "", v[i]);
  fputs("};\n", c);
}

/* The state tensor of path p whose name is `name`: its place in the state
 * block after a frame, as fv_fovea_state. */
static fv_status print_state(FILE *c, const fv_emit_fovea_path *p, const char *name, fv_error *err) {
  const fv_graph *g = p->g;
  int t = -1;
  for (int i = 0; i < g->num_states; i++)
    if (!strcmp(g->tensors[g->states[i].input].name, name)) t = g->states[i].input;
  const int b = t >= 0 ? p->plan->tensor_buf[t] : -1;
  if (b < 0 || p->plan->bufs[b].region != FV_REGION_STATE)
    return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: the %s path keeps no state \"%s\" in its state block", g->path, p->name, name);
  const fv_tensor *ts = &g->tensors[t];
  int64_t d[4];
  fv_tensor_dims4(ts, d);
  char scale[40];
  const char *storage = ts->storage == FV_STORE_S8 ? "FV_FOVEA_S8" : ts->storage == FV_STORE_F16 ? "FV_FOVEA_F16" : "FV_FOVEA_F32";
  fprintf(c, "  {%lld, %s, %s, %d, %lld, %lld, %lld},  /* %s */\n", (long long)p->plan->bufs[b].offset, storage,
          fv_emit_float_lit(ts->storage == FV_STORE_S8 ? ts->q.scale : 0.0f, scale),
          ts->storage == FV_STORE_S8 ? ts->q.zero_point : 0, (long long)(d[0] * d[1]), (long long)d[2], (long long)d[3], name);
  return FV_OK;
}

static fv_status print_states(FILE *c, const fv_emit_foveated_opts *o, const fv_emit_fovea_path *p, fv_error *err) {
  fprintf(c, "/* the %s path's recurrent state: where its state block holds it, and how */\n", p->name);
  fprintf(c, "static const fv_fovea_state %s_states[%d] = {\n", p->name, o->num_states ? o->num_states : 1);
  fv_status st = FV_OK;
  for (int i = 0; !st && i < o->num_states; i++) st = print_state(c, p, o->state_names[i], err);
  if (!o->num_states) fputs("  {0, FV_FOVEA_F32, 0.0f, 0, 0, 0, 0},  /* none: the model is not recurrent */\n", c);
  fputs("};\n\n", c);
  return st;
}

static void print_path(FILE *c, const fv_emit_fovea_path *p) {
  fprintf(c, "{\"%s\", &fv_fovea_%s, %d, %d, %d, %d, %d, %s_states}", p->name, p->name, p->scale, p->w, p->h, p->low_w,
          p->low_h, p->name);
}

/* foveated.c: the plan, in terms of the paths' fv_model records. */
static fv_status write_plan(FILE *c, const fv_emit_foveated_opts *o, fv_error *err) {
  const fv_emit_fovea_path *paths[1 + FV_FOVEA_MAX_RINGS] = {&o->window};
  for (int k = 0; k < o->rings.num_rings; k++) paths[k + 1] = &o->ring[k];
  fputs("/* the paths: the network at the window's size, and at each ring's 1/S (DIR/<path>/) */\n", c);
  for (int k = 0; k <= o->rings.num_rings; k++)
    fprintf(c, "extern const fv_model fv_fovea_%s;  /* %dx%d%s */\n", paths[k]->name, paths[k]->w, paths[k]->h,
            k ? ", padded from the frame's box means" : "");
  fprintf(c, "\n/* The window's origin: the seed [g - R - blend, g + R + blend + 1) of a gaze g on an axis needs\n"
             " * need_lo[phase of its start] more pixels before it and need_hi[phase of its end] after it\n"
             " * (fv_region_need; checked at every gaze of the frame when this was generated). */\n");
  static const char *const need_names[4] = {"need_x_lo", "need_x_hi", "need_y_lo", "need_y_hi"};
  for (int a = 0; a < 4; a++) print_ints(c, need_names[a], o->need[a], o->align);
  fputs("\n/* per recurrent state: its downscale from the padded frame */\n", c);
  const int none = 0;
  print_ints(c, "state_scale", o->num_states ? o->state_scale : &none, o->num_states ? o->num_states : 1);
  fputs("\n", c);
  fv_status st = FV_OK;
  for (int k = 0; !st && k <= o->rings.num_rings; k++) st = print_states(c, o, paths[k], err);
  if (st) return st;
  fprintf(c, "const fv_fovea_plan fv_fovea_compiled = {\n  .frame_w = %d, .frame_h = %d, .pad_w = %d, .pad_h = %d, .align = %d,\n",
          o->frame_w, o->frame_h, o->pad_w, o->pad_h, o->align);
  fprintf(c, "  /* disc radius, blend, rings; each ring's outer radius (the last runs to the edge) */\n"
             "  .rings = {%d, %d, %d, {", o->rings.radius, o->rings.blend, o->rings.num_rings);
  for (int k = 0; k < o->rings.num_rings; k++) fprintf(c, "%s%d", k ? ", " : "", o->rings.outer[k]);
  fprintf(c, "}},\n  .state_margin = %d,\n  .state_refresh = %d,  /* %s */\n", o->state_margin, o->state_refresh,
          o->state_refresh < 0 ? "keep: state no window writes stays as it is"
                               : "frames after which state no window wrote takes ring 1's");
  fprintf(c, "  .x = {%d, %d, %d, %d, need_x_lo, need_x_hi},\n", o->frame_w, o->pad_w, o->align, o->window.w);
  fprintf(c, "  .y = {%d, %d, %d, %d, need_y_lo, need_y_hi},\n", o->frame_h, o->pad_h, o->align, o->window.h);
  fprintf(c, "  .num_states = %d,\n  .state_scale = state_scale,\n  .window = ", o->num_states);
  print_path(c, &o->window);
  fputs(",\n  .ring = {\n", c);
  for (int k = 0; k < o->rings.num_rings; k++) fputs("    ", c), print_path(c, &o->ring[k]), fputs(",\n", c);
  fputs("  },\n};\n", c);
  return FV_OK;
}

static fv_status write_foveated_c(const fv_emit_foveated_opts *o, const char *dir, fv_error *err) {
  char fw[16], fh[16], pw[16], ph[16], al[16];
  snprintf(fw, sizeof fw, "%d", o->frame_w), snprintf(fh, sizeof fh, "%d", o->frame_h);
  snprintf(pw, sizeof pw, "%d", o->pad_w), snprintf(ph, sizeof ph, "%d", o->pad_h), snprintf(al, sizeof al, "%d", o->align);
  const fv_template_var vars[] = {{"MODEL_NAME", o->model_name}, {"SOURCE", o->source}, {"CONFIG", o->config},
                                  {"PRECISION", o->precision},   {"FRAME_W", fw},       {"FRAME_H", fh},
                                  {"PAD_W", pw},                 {"PAD_H", ph},         {"ALIGN", al},
                                  {NULL, NULL}};
  char *text = NULL;
  size_t size = 0;
  FILE *c = open_memstream(&text, &size);
  if (!c) return fv_fail(err, FV_ERR_NOMEM, "%s/foveated.c: out of memory", dir);
  fv_status st = fv_emit_template(c, "foveated.in", "foveated.c", vars, err);
  if (!st) st = write_plan(c, o, err);
  if (fclose(c) && !st) st = fv_fail(err, FV_ERR_NOMEM, "%s/foveated.c: out of memory", dir);
  if (!st) st = fv_emit_write_text(dir, "foveated.c", text, size, err);
  free(text);
  return st;
}

fv_status fv_emit_foveated(const fv_emit_foveated_opts *o, const char *dir, fv_error *err) {
  char paths[256] = "window";
  for (int k = 0; k < o->rings.num_rings; k++)
    snprintf(paths + strlen(paths), sizeof paths - strlen(paths), " %s", o->ring[k].name);
  const fv_template_var vars[] = {{"MODEL_NAME", o->model_name}, {"BOARD_CFLAGS", o->board_cflags ? o->board_cflags : ""},
                                  {"PATHS", paths}, {NULL, NULL}};
  fv_status st = write_foveated_c(o, dir, err);
  if (!st) st = fv_emit_template_file(dir, "Makefile", "foveated.in", vars, err);
  static const char *const runtime[] = {"runtime/platform/foveation.c", "runtime/platform/foveation.h",
                                        "runtime/platform/frame_window.c", "runtime/platform/frame_window.h",
                                        "codegen/templates/foveated_run.c", "runtime/kernels/quantize_ref.c"};
  for (size_t i = 0; !st && i < sizeof runtime / sizeof runtime[0]; i++) st = fv_emit_copy_embedded(dir, runtime[i], err);
  return st;
}
