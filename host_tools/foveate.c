/* Foveated frames on the host (foveate.h). */
#include "foveate.h"

#include "baselines/atrous.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static int imin(int a, int b) { return a < b ? a : b; }
static int imax(int a, int b) { return a > b ? a : b; }
static int round_up(int v, int m) { return (v + m - 1) / m * m; }

static double now_ms(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

static void dims(const fv_graph *g, int t, int64_t d[4]) { fv_tensor_dims4(&g->tensors[t], d); }

static int is_state_in(const fv_graph *g, int t) {
  for (int i = 0; i < g->num_states; i++)
    if (g->states[i].input == t) return 1;
  return 0;
}

static int is_state_out(const fv_graph *g, int t) {
  for (int i = 0; i < g->num_states; i++)
    if (g->states[i].output == t) return 1;
  return 0;
}

static int frame_sized(const fv_foveated *f, int t) {
  int64_t d[4];
  dims(&f->g, t, d);
  return d[2] == f->pad_h && d[3] == f->pad_w;
}

int fv_foveated_input_frame_sized(const fv_foveated *f, int i) {
  const int t = f->g.inputs[i];
  return !is_state_in(&f->g, t) && frame_sized(f, t);
}

/* A tensor's downscale from the padded frame (1 for frame-sized), or 0 when
 * it is not an integer fraction of it on both axes. */
static int tensor_scale(const fv_foveated *f, int t) {
  int64_t d[4];
  dims(&f->g, t, d);
  if (d[3] < 1 || d[2] < 1 || f->pad_w % d[3] || f->pad_h % d[2]) return 0;
  const int s = (int)(f->pad_w / d[3]);
  return f->pad_h / d[2] == s ? s : 0;
}

/* The model's size multiple: its deepest downsampling, taken from the tensor
 * sizes of the graph at the padded frame (a power of two up to 64). */
static int size_multiple(const fv_graph *g, int64_t w, int64_t h) {
  int a = 1;
  for (int t = 0; t < g->num_tensors; t++) {
    int64_t d[4];
    if (g->tensors[t].rank != 4 || g->tensors[t].data) continue;
    fv_tensor_dims4(&g->tensors[t], d);
    if (d[3] <= 1 || d[2] <= 1 || w % d[3] || h % d[2]) continue;
    while (a < 64 && a < w / d[3]) a *= 2;
  }
  return a;
}

/* The seed: a square of radius R + blend around the gaze, in the frame. */
static fv_rect seed_box(const fv_foveated *f, int gx, int gy) {
  const int r = f->o.radius + f->o.blend;
  return (fv_rect){{imax(gy - r, 0), imin(gy + r + 1, f->frame_h)}, {imax(gx - r, 0), imin(gx + r + 1, f->frame_w)}};
}

/* The rect of the padded frame that the seed's composited outputs need, over
 * every input (state inputs scaled up to frame pixels). */
static fv_status need_for(fv_foveated *f, fv_rect seed, fv_rect *out, fv_error *err) {
  fv_rect *need = calloc((size_t)f->g.num_tensors, sizeof *need);
  if (!need) return fv_fail(err, FV_ERR_NOMEM, "out of memory");
  for (int k = 0; k < f->g.num_outputs; k++) {
    const int t = f->g.outputs[k];
    if (frame_sized(f, t) && !is_state_out(&f->g, t)) need[t] = seed;
  }
  fv_region_need(&f->g, need);
  fv_rect u = seed;
  for (int i = 0; i < f->g.num_inputs; i++) {
    const int t = f->g.inputs[i], s = tensor_scale(f, t);
    const fv_rect n = need[t];
    if (fv_rect_empty(n) || !s || !(frame_sized(f, t) || is_state_in(&f->g, t))) continue;  /* not per pixel */
    u.rows.lo = imin(u.rows.lo, n.rows.lo * s), u.rows.hi = imax(u.rows.hi, n.rows.hi * s);
    u.cols.lo = imin(u.cols.lo, n.cols.lo * s), u.cols.hi = imax(u.cols.hi, n.cols.hi * s);
  }
  free(need);
  *out = u;
  return FV_OK;
}

/* The window's extent on one axis: the widest need over every phase of the
 * gaze against the grid, from the grid point below it, rounded to the grid. */
static fv_status window_size(fv_foveated *f, fv_error *err) {
  int w = 0, h = 0;
  for (int p = 0; p < f->align; p++) {
    const int gx = imin(f->frame_w / 2 + p, f->frame_w - 1), gy = imin(f->frame_h / 2 + p, f->frame_h - 1);
    fv_rect n;
    fv_status st = need_for(f, seed_box(f, gx, gy), &n, err);
    if (st) return st;
    w = imax(w, n.cols.hi - n.cols.lo / f->align * f->align);
    h = imax(h, n.rows.hi - n.rows.lo / f->align * f->align);
  }
  f->win_w = imin(round_up(w, f->align), f->pad_w);
  f->win_h = imin(round_up(h, f->align), f->pad_h);
  return FV_OK;
}

static fv_status prepare_at(fv_host_model *m, const char *model, const fv_run_precision *prec, int w, int h,
                            fv_error *err) {
  fv_status st = fv_host_model_load(m, model, err);
  fv_bind bind = {.height = h, .width = w};
  if (!st) st = fv_host_model_prepare_as(m, &bind, prec, err);
  return st;
}

fv_status fv_fovea_opts_check(const fv_fovea_opts *o, fv_error *err) {
  if (o->radius < 1 || o->blend < 0 || o->periph_scale < 1 || (o->periph_scale & (o->periph_scale - 1)) ||
      o->state_margin < 0 || o->state_refresh < FV_STATE_AUTO || o->num_rings < 0 || o->num_rings > FV_MAX_RINGS)
    return fv_fail(err, FV_ERR_ARG, "foveation: radius >= 1, blend >= 0, margin >= 0 and a power-of-two periphery scale");
  int inner = o->radius;
  for (int i = 0; i + 1 < o->num_rings; i++) {
    if (o->rings[i].outer < inner + o->blend)
      return fv_fail(err, FV_ERR_ARG, "foveation: ring %d ends at %d px, within the %d px blend of the ring inside it",
                     i + 1, o->rings[i].outer, o->blend);
    inner = o->rings[i].outer;
  }
  return FV_OK;
}

/* The ring geometry of f, as the shared arithmetic takes it. */
static fv_fovea_rings rings_of(const fv_foveated *f) {
  fv_fovea_rings r = {f->o.radius, f->o.blend, f->num_rings, {0}};
  for (int j = 0; j < f->num_rings; j++) r.outer[j] = f->rings[j].spec.outer;
  return r;
}

int fv_foveated_ring_of(const fv_foveated *f, int64_t d2, float *w) {
  const fv_fovea_rings r = rings_of(f);
  return fv_fovea_ring_of(&r, d2, w);
}

/* The size multiple of a model (its deepest downsampling), found at the frame
 * rounded up to 64, which every multiple divides; g is left prepared there. */
static fv_status model_align(const char *model, int frame_w, int frame_h, fv_graph *g, int *align, fv_error *err) {
  fv_status st = fv_onnx_load(model, g, err);
  fv_bind bind = {.height = round_up(frame_h, 64), .width = round_up(frame_w, 64)};
  if (!st) st = fv_graph_prepare(g, &bind, err);
  if (!st) *align = size_multiple(g, bind.width, bind.height);
  return st;
}

/* The rings outside the disc: the options' or one network ring at 1/periph_scale. */
static fv_status plan_rings(fv_foveated *f, const char *model, fv_error *err) {
  const fv_fovea_opts *o = &f->o;
  f->num_rings = o->num_rings ? o->num_rings : 1;
  for (int i = 0; i < f->num_rings; i++) {
    fv_ring *r = &f->rings[i];
    if (o->num_rings) r->spec = o->rings[i];
    else r->spec = (fv_ring_spec){.kind = FV_RING_NETWORK, .scale = o->periph_scale};
    if (i == f->num_rings - 1) r->spec.outer = 1 << 30;
    if (r->spec.kind != FV_RING_NETWORK) continue;
    if (!r->spec.model[0]) snprintf(r->spec.model, sizeof r->spec.model, "%s", model);
    const int s = r->spec.scale;
    r->low_w = (f->frame_w + s - 1) / s, r->low_h = (f->frame_h + s - 1) / s;
    fv_graph g;
    memset(&g, 0, sizeof g);
    fv_status st = model_align(r->spec.model, r->low_w, r->low_h, &g, &r->align, err);
    fv_graph_free(&g);
    if (st) return st;
  }
  if (f->rings[0].spec.kind == FV_RING_NETWORK) f->low_w = f->rings[0].low_w, f->low_h = f->rings[0].low_h;
  return FV_OK;
}

fv_status fv_foveated_plan(fv_foveated *f, const char *model, int frame_w, int frame_h, const fv_fovea_opts *o,
                           fv_error *err) {
  memset(f, 0, sizeof *f);
  f->o = *o;
  fv_status st = fv_fovea_opts_check(o, err);
  if (st) return st;
  f->frame_w = frame_w, f->frame_h = frame_h;
  st = model_align(model, frame_w, frame_h, &f->g, &f->align, err);
  fv_graph_free(&f->g);
  if (st) return st;
  f->pad_w = round_up(frame_w, f->align), f->pad_h = round_up(frame_h, f->align);
  fv_bind bind = {.height = f->pad_h, .width = f->pad_w};
  st = fv_onnx_load(model, &f->g, err);
  if (!st) st = fv_graph_prepare(&f->g, &bind, err);
  if (!st) st = window_size(f, err);
  if (!st) st = plan_rings(f, model, err);
  return st;
}

/* The graph outputs a ring fills: frame-sized, not state.  An atrous ring has
 * the one 3-channel image output; a network ring, the same names. */
static fv_status init_ring(fv_foveated *f, fv_ring *r, const char *model, const fv_run_precision *prec, fv_error *err) {
  if (!(r->out = calloc((size_t)f->g.num_outputs + 1, sizeof *r->out))) return fv_fail(err, FV_ERR_NOMEM, "out of memory");
  if (r->spec.kind == FV_RING_NETWORK) {
    fv_status st = prepare_at(&r->m, r->spec.model, prec, round_up(r->low_w, r->align), round_up(r->low_h, r->align), err);
    if (st) return st;
    for (int i = 0; i < r->m.graph.num_inputs; i++) {  /* a ring model takes only what the frame gives */
      const int rt = r->m.graph.inputs[i];
      if (!fv_host_model_is_state_input(&r->m, rt) && fv_graph_find_tensor(&f->g, r->m.graph.tensors[rt].name) < 0)
        return fv_fail(err, FV_ERR_ARG, "%s: ring model %s takes input \"%s\", which %s has not", model, r->spec.model,
                       r->m.graph.tensors[rt].name, model);
    }
  }
  for (int k = 0; k < f->g.num_outputs; k++) {
    const int t = f->g.outputs[k];
    if (is_state_out(&f->g, t) || !frame_sized(f, t)) continue;
    const char *name = f->g.tensors[t].name;
    int64_t d[4];
    dims(&f->g, t, d);
    size_t n = (size_t)(d[0] * d[1]) * f->frame_w * f->frame_h;
    if (r->spec.kind == FV_RING_ATROUS) {
      if (d[0] * d[1] != 3)
        return fv_fail(err, FV_ERR_ARG, "%s: the atrous ring makes a 3-channel image, output \"%s\" has %lld channels",
                       model, name, (long long)(d[0] * d[1]));
    } else {
      const int rt = fv_graph_find_tensor(&r->m.graph, name);
      int64_t rd[4] = {0};
      if (rt >= 0) dims(&r->m.graph, rt, rd);
      if (rt < 0 || rd[0] * rd[1] != d[0] * d[1])
        return fv_fail(err, FV_ERR_ARG, "%s: ring model %s has no output \"%s\" of %lld channels", model,
                       r->spec.model, name, (long long)(d[0] * d[1]));
      n = (size_t)fv_tensor_count(&r->m.graph.tensors[rt]);
    }
    if (!(r->out[k] = malloc(n * sizeof(float)))) return fv_fail(err, FV_ERR_NOMEM, "out of memory");
  }
  return FV_OK;
}

/* Whether ring 0 can feed the state outside the window: the same model. */
static int ring_feeds_state(const fv_foveated *f, const char *model) {
  return f->rings[0].spec.kind == FV_RING_NETWORK && !strcmp(f->rings[0].spec.model, model);
}

fv_status fv_foveated_init(fv_foveated *f, const char *model, const fv_run_precision *prec, int frame_w, int frame_h,
                           const fv_fovea_opts *o, fv_error *err) {
  fv_status st = fv_foveated_plan(f, model, frame_w, frame_h, o, err);
  if (st) return st;
  st = prepare_at(&f->fov, model, prec, f->win_w, f->win_h, err);
  for (int i = 0; !st && i < f->num_rings; i++) st = init_ring(f, &f->rings[i], model, prec, err);
  if (st) return st;
  if (o->state_refresh == FV_STATE_AUTO)
    f->o.state_refresh = ring_feeds_state(f, model) ? FV_STATE_REFRESH_FRAMES : FV_STATE_KEEP;
  else if (o->state_refresh != FV_STATE_KEEP && f->g.num_states && !ring_feeds_state(f, model))
    return fv_fail(err, FV_ERR_ARG, "%s: state refresh needs the first ring to be the same network", model);
  const size_t blocks = (size_t)(f->pad_w / f->align) * (f->pad_h / f->align);
  f->state = calloc((size_t)f->g.num_states + 1, sizeof *f->state);
  f->state_age = malloc((blocks + 1) * sizeof *f->state_age);
  if (!f->state || !f->state_age) return fv_fail(err, FV_ERR_NOMEM, "out of memory");
  for (size_t b = 0; b < blocks; b++) f->state_age[b] = 1 << 20;  /* never written: older than any refresh */
  for (int i = 0; i < f->g.num_states; i++) {
    const int t = f->g.states[i].input;
    if (!tensor_scale(f, t) || (f->win_w / tensor_scale(f, t)) * tensor_scale(f, t) != f->win_w ||
        f->align % tensor_scale(f, t))
      return fv_fail(err, FV_ERR_ARG, "%s: state \"%s\" is not on the frame's grid", model, f->g.tensors[t].name);
    f->state[i] = calloc((size_t)fv_tensor_count(&f->g.tensors[t]), sizeof(float));
    if (!f->state[i]) return fv_fail(err, FV_ERR_NOMEM, "out of memory");
  }
  for (int i = 0; i < f->g.num_inputs; i++) {
    const int t = f->g.inputs[i], ft = fv_graph_find_tensor(&f->fov.graph, f->g.tensors[t].name);
    if (ft < 0) return fv_fail(err, FV_ERR_ARG, "%s: input \"%s\" cannot be foveated", model, f->g.tensors[t].name);
    if (!is_state_in(&f->g, t) && !frame_sized(f, t) &&
        fv_tensor_count(&f->fov.graph.tensors[ft]) != fv_tensor_count(&f->g.tensors[t]))
      return fv_fail(err, FV_ERR_ARG, "%s: input \"%s\" scales with the frame but is not frame-sized", model,
                     f->g.tensors[t].name);
  }
  return FV_OK;
}

/* The window of tensor t (at downscale s) for the foveal window of the frame. */
static fv_window scaled(const fv_foveated *f, int s, int real) {
  if (real) return (fv_window){f->win.x0, f->win.y0, f->win.w, f->win.h, f->frame_w, f->frame_h};
  return (fv_window){f->win.x0 / s, f->win.y0 / s, f->win.w / s, f->win.h / s, f->pad_w / s, f->pad_h / s};
}

/* Ring j's result as the composite reads it: its network's output at 1/S,
 * upsampled bilinearly, or the full-size filter result. */
static fv_fovea_layer ring_layer(const fv_foveated *f, int j, int k) {
  const fv_ring *r = &f->rings[j];
  if (r->spec.kind == FV_RING_ATROUS) return (fv_fovea_layer){r->out[k], 1, 1, f->frame_w, f->frame_h, f->frame_w, f->frame_h};
  return (fv_fovea_layer){r->out[k], 0, r->spec.scale, r->low_w, r->low_h, round_up(r->low_w, r->align),
                          round_up(r->low_h, r->align)};
}

/* Frame-sized output k: the foveal window's pixels inside the disc, each ring
 * in its annulus, a linear ramp in radius over the blend width at each seam. */
static void composite(const fv_foveated *f, int gx, int gy, int k, int channels, const float *fov, float *out) {
  const fv_fovea_rings rings = rings_of(f);
  fv_fovea_layer layers[FV_MAX_RINGS];
  for (int j = 0; j < f->num_rings; j++) layers[j] = ring_layer(f, j, k);
  fv_fovea_composite(&rings, &f->win, gx, gy, channels, fov, layers, out, NULL);
}

int64_t fv_foveated_output_count(const fv_foveated *f, int k, int64_t d[4]) {
  const int t = f->g.outputs[k];
  if (is_state_out(&f->g, t)) {
    dims(&f->g, t, d);  /* the full-frame state */
  } else if (frame_sized(f, t)) {
    dims(&f->g, t, d);
    d[2] = f->frame_h, d[3] = f->frame_w;
  } else {
    dims(&f->fov.graph, fv_graph_find_tensor(&f->fov.graph, f->g.tensors[t].name), d);
  }
  return d[0] * d[1] * d[2] * d[3];
}

/* Places the window over the need of the gaze's seed: its origin on the grid
 * below the need, moved in to stay inside the padded frame. */
static fv_status place_window(fv_foveated *f, int gx, int gy, fv_error *err) {
  fv_rect n;
  fv_status st = need_for(f, seed_box(f, gx, gy), &n, err);
  if (st) return st;
  const int x0 = imin(n.cols.lo / f->align * f->align, f->pad_w - f->win_w);
  const int y0 = imin(n.rows.lo / f->align * f->align, f->pad_h - f->win_h);
  if (n.cols.hi > x0 + f->win_w || n.rows.hi > y0 + f->win_h)
    return fv_fail(err, FV_ERR_ARG, "foveation: gaze %d,%d needs more than the %dx%d window", gx, gy, f->win_w,
                   f->win_h);
  f->win = (fv_window){x0, y0, f->win_w, f->win_h, f->frame_w, f->frame_h};
  return FV_OK;
}

/* The frame-sized input called name, or NULL. */
static const float *input_named(const fv_foveated *f, const float *const *inputs, const char *name, int channels) {
  for (int i = 0; i < f->g.num_inputs; i++) {
    const fv_tensor *t = &f->g.tensors[f->g.inputs[i]];
    if (!strcmp(t->name, name) && fv_foveated_input_frame_sized(f, i) && fv_tensor_count(t) / (f->pad_w * f->pad_h) == channels)
      return inputs[i];
  }
  return NULL;
}

/* The atrous ring: fovea baseline atrous on the frame's G-buffer inputs. */
static fv_status run_atrous(const fv_foveated *f, fv_ring *r, const float *const *inputs, fv_error *err) {
  const size_t plane = (size_t)f->frame_w * f->frame_h;
  const float *color = input_named(f, inputs, "color", 3), *albedo = input_named(f, inputs, "albedo", 3);
  const float *normal = input_named(f, inputs, "normal", 3), *depth = input_named(f, inputs, "depth", 1);
  if (!color || !albedo || !normal || !depth)
    return fv_fail(err, FV_ERR_ARG, "%s: the atrous ring needs frame inputs color, albedo, normal (3 channels) and depth",
                   f->g.path);
  fv_gbuffer g = {.width = f->frame_w, .height = f->frame_h, .depth = depth};
  for (int c = 0; c < 3; c++) g.color[c] = color + c * plane, g.albedo[c] = albedo + c * plane, g.normal[c] = normal + c * plane;
  fv_atrous_params p;
  fv_atrous_defaults(&p);
  float *scratch = malloc((fv_atrous_scratch_floats(f->frame_w, f->frame_h) + 1) * sizeof *scratch);
  if (!scratch) return fv_fail(err, FV_ERR_NOMEM, "out of memory");
  fv_status st = FV_OK;
  for (int k = 0; !st && k < f->g.num_outputs; k++)
    if (r->out[k]) {
      float *const out[3] = {r->out[k], r->out[k] + plane, r->out[k] + 2 * plane};
      st = fv_atrous(&g, &p, scratch, out, err);
    }
  free(scratch);
  return st;
}

/* A network ring: its frame-sized inputs box-downsampled to 1/scale, run,
 * its frame-sized outputs kept in r->out; it carries its own state. */
static fv_status run_network_ring(const fv_foveated *f, fv_ring *r, const float *const *inputs, float *buf, float *low,
                                  fv_error *err) {
  for (int i = 0; i < f->g.num_inputs; i++) {
    const int t = f->g.inputs[i], rt = fv_graph_find_tensor(&r->m.graph, f->g.tensors[t].name);
    if (is_state_in(&f->g, t) || rt < 0 || fv_host_model_is_state_input(&r->m, rt)) continue;
    if (!frame_sized(f, t)) {
      fv_interp_write(&r->m.interp, rt, inputs[i]);
      continue;
    }
    int64_t d[4], rd[4];
    dims(&f->g, t, d);
    dims(&r->m.graph, rt, rd);
    const int ch = (int)(d[0] * d[1]);
    fv_fovea_box_down(ch, inputs[i], f->frame_w, f->frame_h, r->spec.scale, low);
    const fv_window lw = {0, 0, (int)rd[3], (int)rd[2], r->low_w, r->low_h};
    fv_window_gather(&lw, ch, low, buf);
    fv_interp_write(&r->m.interp, rt, buf);
  }
  fv_status st = fv_interp_run(&r->m.interp, err);
  if (st) return st;
  for (int k = 0; k < f->g.num_outputs; k++)
    if (r->out[k]) fv_interp_read(&r->m.interp, fv_graph_find_tensor(&r->m.graph, f->g.tensors[f->g.outputs[k]].name), r->out[k]);
  fv_host_model_carry_state(&r->m);
  return FV_OK;
}

/* The state outside the window that no window wrote for more than
 * state_refresh frames becomes ring 0's (the same network at 1/S), nearest
 * upsampled; block by block of align x align frame pixels. */
static void refresh_state(fv_foveated *f, int x0, int y0, int x1, int y1, float *buf) {
  const int a = f->align, bw = f->pad_w / a, bh = f->pad_h / a;
  fv_fovea_age_blocks(f->state_age, bw, bh, a, x0, y0, x1, y1);
  if (f->o.state_refresh == FV_STATE_KEEP) return;
  fv_ring *r = &f->rings[0];
  for (int i = 0; i < f->g.num_states; i++) {
    const int t = f->g.states[i].input, s = tensor_scale(f, t), rt = fv_graph_find_tensor(&r->m.graph, f->g.tensors[t].name);
    int64_t d[4], rd[4];
    dims(&f->g, t, d);
    dims(&r->m.graph, rt, rd);
    fv_interp_read(&r->m.interp, rt, buf);  /* after its carry: the state of the next frame */
    fv_fovea_refresh_state(f->state_age, bw, bh, a, f->o.state_refresh, (int)(d[0] * d[1]), (int)d[2], (int)d[3], s, buf,
                           (int)rd[2], (int)rd[3], r->spec.scale, f->state[i]);
  }
}

/* Floats of scratch a frame needs: the largest tensor of any path. */
static size_t scratch_floats(const fv_foveated *f) {
  size_t most = 0;
  const fv_graph *gs[FV_MAX_RINGS + 1] = {&f->g};
  for (int j = 0; j < f->num_rings; j++) gs[j + 1] = f->rings[j].spec.kind == FV_RING_NETWORK ? &f->rings[j].m.graph : NULL;
  for (int j = 0; j <= f->num_rings; j++)
    for (int t = 0; gs[j] && t < gs[j]->num_tensors; t++)
      if (gs[j]->tensors[t].rank >= 1 && !gs[j]->tensors[t].data && (size_t)fv_tensor_count(&gs[j]->tensors[t]) > most)
        most = (size_t)fv_tensor_count(&gs[j]->tensors[t]);
  return most + 1;
}

/* The foveal window's inputs: frame-sized ones gathered, state from the full-frame state. */
static void write_window_inputs(fv_foveated *f, const float *const *inputs, float *buf) {
  for (int i = 0; i < f->g.num_inputs; i++) {
    const int t = f->g.inputs[i], ft = fv_graph_find_tensor(&f->fov.graph, f->g.tensors[t].name);
    int64_t d[4];
    dims(&f->g, t, d);
    if (is_state_in(&f->g, t)) {
      int k = 0;
      while (f->g.states[k].input != t) k++;
      const fv_window w = scaled(f, tensor_scale(f, t), 0);
      fv_window_gather(&w, (int)(d[0] * d[1]), f->state[k], buf);
      fv_interp_write(&f->fov.interp, ft, buf);
    } else if (!frame_sized(f, t)) {
      fv_interp_write(&f->fov.interp, ft, inputs[i]);
    } else {
      fv_window_gather(&f->win, (int)(d[0] * d[1]), inputs[i], buf);
      fv_interp_write(&f->fov.interp, ft, buf);
    }
  }
}

/* The window's state outputs into the full-frame state, but for a margin
 * inside the window's inner sides, where the crop's zero padding and stale
 * state reach; then the refresh of what no window wrote. */
static void write_back_state(fv_foveated *f, float *buf) {
  int r[4];
  fv_fovea_written_rect(&f->win, f->pad_w, f->pad_h, f->o.state_margin, r);
  const int x0 = r[0], y0 = r[1], x1 = r[2], y1 = r[3];
  for (int j = 0; j < f->g.num_states; j++) {
    const int t = f->g.states[j].output, s = tensor_scale(f, t);
    int64_t d[4];
    dims(&f->g, t, d);
    fv_interp_read(&f->fov.interp, fv_graph_find_tensor(&f->fov.graph, f->g.tensors[t].name), buf);
    const fv_window w = scaled(f, s, 0);
    fv_window_scatter(&w, (int)(d[0] * d[1]), buf, f->state[j], x0 / s, y0 / s, x1 / s, y1 / s);
  }
  if (f->g.num_states) refresh_state(f, x0, y0, x1, y1, buf);
}

/* One axis of the need offsets: gaze g on the axis (the other at centre),
 * its seed [g - reach, g + reach + 1) and the need [lo, hi) of it. */
static fv_status need_on_axis(fv_foveated *f, int axis, int g, fv_span *seed, fv_span *need, fv_error *err) {
  const int cx = axis ? f->frame_w / 2 : g, cy = axis ? g : f->frame_h / 2;
  const fv_rect box = seed_box(f, cx, cy);
  fv_rect n;
  fv_status st = need_for(f, box, &n, err);
  *seed = axis ? box.rows : box.cols, *need = axis ? n.rows : n.cols;
  return st;
}

fv_status fv_foveated_need_offsets(fv_foveated *f, int axis, int *need_lo, int *need_hi, fv_error *err) {
  const int frame = axis ? f->frame_h : f->frame_w, pad = axis ? f->pad_h : f->pad_w, size = axis ? f->win_h : f->win_w;
  const int reach = f->o.radius + f->o.blend, base = frame / 2 / f->align * f->align;
  for (int p = 0; p < f->align; p++) need_lo[p] = need_hi[p] = 0;
  for (int g = base; g < base + 2 * f->align && g < frame; g++) {  /* every phase of both seed ends */
    fv_span seed, need;
    fv_status st = need_on_axis(f, axis, g, &seed, &need, err);
    if (st) return st;
    need_lo[seed.lo % f->align] = seed.lo - need.lo, need_hi[seed.hi % f->align] = need.hi - seed.hi;
  }
  /* the offsets must give place_window's origin at every gaze of the axis */
  const fv_fovea_axis a = {frame, pad, f->align, size, need_lo, need_hi};
  for (int g = 0; g < frame; g++) {
    fv_span seed, need;
    fv_status st = need_on_axis(f, axis, g, &seed, &need, err);
    if (st) return st;
    const int x0 = imin(need.lo / f->align * f->align, pad - size), fits = need.hi <= x0 + size;
    int origin;
    const int ok = fv_fovea_place_axis(&a, g, reach, &origin) == 0;
    if (ok != fits || (fits && origin != x0))
      return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: foveation: the need of gaze %s %d is not the offsets' (origin %d, not %d)",
                     f->g.path, axis ? "y" : "x", g, origin, x0);
  }
  return FV_OK;
}

fv_status fv_foveated_frame(fv_foveated *f, int gx, int gy, const float *const *inputs, float **outputs,
                            fv_error *err) {
  if (gx < 0 || gy < 0 || gx >= f->frame_w || gy >= f->frame_h)
    return fv_fail(err, FV_ERR_ARG, "gaze %d,%d is outside the %dx%d frame", gx, gy, f->frame_w, f->frame_h);
  fv_status st = place_window(f, gx, gy, err);
  if (st) return st;
  double t0 = now_ms();
  const size_t most = scratch_floats(f);
  float *buf = malloc(most * sizeof *buf), *low = malloc(most * sizeof *low);
  if (!buf || !low) {
    st = fv_fail(err, FV_ERR_NOMEM, "out of memory");
    goto done;
  }
  write_window_inputs(f, inputs, buf);
  double t1 = now_ms();
  if ((st = fv_interp_run(&f->fov.interp, err))) goto done;
  double t2 = now_ms();
  for (int j = 0; j < f->num_rings; j++) {
    fv_ring *r = &f->rings[j];
    const double r0 = now_ms();
    st = r->spec.kind == FV_RING_ATROUS ? run_atrous(f, r, inputs, err) : run_network_ring(f, r, inputs, buf, low, err);
    if (st) goto done;
    r->ms += now_ms() - r0;
  }
  double t3 = now_ms();
  write_back_state(f, buf);
  for (int k = 0; k < f->g.num_outputs; k++) {
    const int t = f->g.outputs[k], ft = fv_graph_find_tensor(&f->fov.graph, f->g.tensors[t].name);
    int64_t d[4];
    dims(&f->g, t, d);
    if (!outputs[k]) continue;
    if (is_state_out(&f->g, t)) {
      int j = 0;
      while (f->g.states[j].output != t) j++;
      memcpy(outputs[k], f->state[j], (size_t)fv_tensor_count(&f->g.tensors[t]) * sizeof(float));
    } else if (!frame_sized(f, t)) {
      fv_interp_read(&f->fov.interp, ft, outputs[k]);
    } else {
      fv_interp_read(&f->fov.interp, ft, buf);
      composite(f, gx, gy, k, (int)(d[0] * d[1]), buf, outputs[k]);
    }
  }
  f->fov_ms += t2 - t1, f->per_ms += t3 - t2, f->rest_ms += (t1 - t0) + (now_ms() - t3);
  f->frames++;
done:
  free(buf), free(low);
  return st;
}

void fv_foveated_free(fv_foveated *f) {
  if (f->state)
    for (int i = 0; i < f->g.num_states; i++) free(f->state[i]);
  free(f->state);
  free(f->state_age);
  fv_host_model_free(&f->fov);
  for (int j = 0; j < f->num_rings; j++) {
    if (f->rings[j].out)
      for (int k = 0; k < f->g.num_outputs; k++) free(f->rings[j].out[k]);
    free(f->rings[j].out);
    if (f->rings[j].spec.kind == FV_RING_NETWORK) fv_host_model_free(&f->rings[j].m);
  }
  fv_graph_free(&f->g);
  memset(f, 0, sizeof *f);
}
