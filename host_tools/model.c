#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "io/fvq.h"
#include "io/npy.h"
#include "model.h"
#include "../codegen/shape.h"

/* "fovea.bind.<tensor>" = "layer.C1,layer.C2,..." or "@attribute" */
static fv_status parse_binding(const fv_graph *g, int tensor, fv_binding *b, fv_error *err) {
  char key[600];
  snprintf(key, sizeof key, "fovea.bind.%s", g->tensors[tensor].name);
  const char *v = fv_graph_meta(g, key);
  memset(b, 0, sizeof *b);
  b->tensor = tensor;
  if (!v) return FV_OK;
  if (v[0] == '@') {
    snprintf(b->attr, sizeof b->attr, "%s", v + 1);
    return FV_OK;
  }
  const char *p = v;
  while (*p) {
    const char *comma = strchr(p, ',');
    size_t len = comma ? (size_t)(comma - p) : strlen(p);
    if (b->num_channels == FV_MAX_BIND_CHANNELS || len == 0 || len >= sizeof b->channels[0])
      return fv_fail(err, FV_ERR_FORMAT, "%s: metadata %s: bad channel list \"%s\"", g->path, key, v);
    memcpy(b->channels[b->num_channels], p, len);
    b->channels[b->num_channels++][len] = 0;
    p += len + (comma ? 1 : 0);
  }
  return FV_OK;
}

fv_status fv_host_model_load(fv_host_model *m, const char *path, fv_error *err) {
  memset(m, 0, sizeof *m);
  fv_status st = fv_onnx_load(path, &m->graph, err);
  if (st) return st;
  const fv_graph *g = &m->graph;
  if (g->num_inputs > 32 || g->num_outputs > 32) {
    fv_graph_free(&m->graph);
    return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: more than 32 inputs or outputs", path);
  }
  for (int i = 0; !st && i < g->num_inputs; i++) st = parse_binding(g, g->inputs[i], &m->inputs[m->num_inputs++], err);
  for (int i = 0; !st && i < g->num_outputs; i++) st = parse_binding(g, g->outputs[i], &m->outputs[m->num_outputs++], err);
  if (st) fv_graph_free(&m->graph);
  return st;
}

int fv_parse_precision(const char *s, fv_run_precision *p) {
  /* all of it: fovea run declares p on the stack and fills only qparams after
   * this, and prepare reads ranges_from and choice */
  memset(p, 0, sizeof *p);
  p->acc = FV_PRECISION_FP32;
  if (!strcmp(s, "fp32")) p->mode = FV_MODE_FP32;
  else if (!strcmp(s, "fp32-fast")) p->mode = FV_MODE_FP32, p->acc = FV_PRECISION_FP32_FAST;
  else if (!strcmp(s, "fp32-acc64")) p->mode = FV_MODE_FP32, p->acc = FV_PRECISION_FP32_ACC64;
  else if (!strcmp(s, "fp16")) p->mode = FV_MODE_FP16;
  else if (!strcmp(s, "fp16-acc16")) p->mode = FV_MODE_FP16, p->acc = FV_PRECISION_F16_ACC16;
  else if (!strcmp(s, "int8")) p->mode = FV_MODE_INT8;
  else if (!strcmp(s, "mixed")) p->mode = FV_MODE_MIXED;
  else return -1;
  return 0;
}

/* The frame's size: the bind's, or the given shapes' "height" and "width" dims. */
static void frame_size(const fv_graph *g, const fv_bind *b, int64_t *h, int64_t *w) {
  *h = b->height, *w = b->width;
  for (int k = 0; k < b->num_shapes && !(b->height && b->width); k++) {
    int t = fv_graph_find_tensor(g, b->shape_names[k]);
    for (int j = 0; t >= 0 && g->tensors[t].rank <= 4 && j < g->tensors[t].rank; j++) {
      int64_t v = b->shapes[k][4 - g->tensors[t].rank + j];
      if (fv_tensor_axis_is(&g->tensors[t], j, "height") && !*h) *h = v;
      if (fv_tensor_axis_is(&g->tensors[t], j, "width") && !*w) *w = v;
    }
  }
}

static int64_t round_up(int64_t v, int64_t m) { return (v + m - 1) / m * m; }

static int64_t lcm(int64_t a, int64_t b) {
  int64_t x = a, y = b;
  while (y) {
    int64_t r = x % y;
    x = y, y = r;
  }
  return a / x * b;
}

int fv_host_size_multiple(const char *path, const fv_graph *g, int64_t multiple[2]) {
  if (!fv_graph_size_multiple(g, multiple)) return 0;  /* no frame-sized input */
  const char *meta = fv_graph_meta(g, "fovea.size_multiple");
  long long k = meta ? atoll(meta) : 0;
  if (k >= 1 && k <= 1024) {  /* the exporter says (docs/model-format.md) */
    multiple[0] = lcm(k, multiple[0]), multiple[1] = lcm(k, multiple[1]);
    return 0;
  }
  if (multiple[0] > 1 || multiple[1] > 1) return 0;
  /* 3M: odd above M, so that a graph needing 2M fails at it */
  for (int64_t m = 1; m <= 1024; m *= 2) {
    fv_graph probe;
    fv_error e = {0};
    if (fv_onnx_load(path, &probe, &e)) return 0;
    fv_bind b = {.height = 3 * lcm(m, multiple[0]), .width = 3 * lcm(m, multiple[1])};
    fv_status st = fv_graph_prepare(&probe, &b, &e);
    fv_graph_free(&probe);
    if (!st) {
      multiple[0] = lcm(m, multiple[0]), multiple[1] = lcm(m, multiple[1]);
      return m > 1;
    }
  }
  return 0;
}

/* Whether the graph at path takes bind as it is (a probed multiple may be a
 * minimum rather than a multiple: a valid convolution). */
static int takes_as_is(const char *path, const fv_bind *bind) {
  fv_graph probe;
  fv_error e = {0};
  if (fv_onnx_load(path, &probe, &e)) return 0;
  int ok = !fv_graph_prepare(&probe, bind, &e);
  fv_graph_free(&probe);
  return ok;
}

/* The bind at the padded size (pb; its shapes in shapes), m->win and m->padded
 * set; a frame below the model's minimum is refused. */
static fv_status pad_bind(fv_host_model *m, const fv_bind *bind, const char *frame, fv_bind *pb, int64_t (*shapes)[4],
                          fv_error *err) {
  const fv_graph *g = &m->graph;
  int64_t mult[2], fh, fw;
  *pb = *bind;
  m->padded = 0;
  memset(&m->win, 0, sizeof m->win);
  if (!fv_graph_size_multiple(g, mult)) return FV_OK;
  const int probed = fv_host_size_multiple(g->path, g, mult);
  frame_size(g, bind, &fh, &fw);
  if (fh <= 0 || fw <= 0 || fh > (1 << 30) || fw > (1 << 30)) return FV_OK;  /* not a frame: the graph says why */
  if (fh < mult[0] || fw < mult[1])
    return fv_fail(err, FV_ERR_SHAPE, "%s: frame is %lldx%lld, below the model's minimum of %lldx%lld", frame ? frame : g->path,
                   (long long)fw, (long long)fh, (long long)mult[1], (long long)mult[0]);
  const int64_t ph = round_up(fh, mult[0]), pw = round_up(fw, mult[1]);
  if ((ph != fh || pw != fw) && probed && takes_as_is(g->path, bind)) return FV_OK;
  m->win = fv_window_padded((int)fw, (int)fh, 1);
  m->win.w = (int)pw, m->win.h = (int)ph;
  m->padded = ph != fh || pw != fw;
  if (!m->padded) return FV_OK;
  if (bind->num_shapes > 32) return fv_fail(err, FV_ERR_ARG, "%s: more than 32 input shapes", g->path);
  if (bind->height && bind->width) pb->height = ph, pb->width = pw;
  for (int k = 0; k < bind->num_shapes; k++) {
    memcpy(shapes[k], bind->shapes[k], sizeof shapes[k]);
    int t = fv_graph_find_tensor(g, bind->shape_names[k]);
    for (int j = 0; t >= 0 && g->tensors[t].rank <= 4 && j < g->tensors[t].rank; j++) {
      int64_t *v = &shapes[k][4 - g->tensors[t].rank + j];
      if (fv_tensor_axis_is(&g->tensors[t], j, "height") && *v == fh) *v = ph;
      if (fv_tensor_axis_is(&g->tensors[t], j, "width") && *v == fw) *v = pw;
    }
  }
  pb->shapes = (const int64_t(*)[4])shapes;
  return FV_OK;
}

/* frame: what the sizes came from (an EXR frame or an .npy frame directory),
 * named first when the graph cannot take them: the error is the frame's. */
fv_status fv_host_model_shape(fv_host_model *m, const fv_bind *given, const fv_run_precision *p, const char *frame,
                              int lower, fv_error *err) {
  if (m->shaped) return fv_fail(err, FV_ERR_ARG, "%s: already prepared", m->graph.path);
  fv_graph *g = &m->graph;
  fv_bind padded_bind;
  int64_t shapes[32][4];
  const fv_bind *bind = &padded_bind;
  fv_status st = pad_bind(m, given, frame, &padded_bind, shapes, err);
  if (st) return st;
  st = fv_graph_prepare(g, bind, err);
  if (st && frame && err) {
    char why[sizeof err->msg];
    snprintf(why, sizeof why, "%s", err->msg);
    if (given->height && given->width)
      fv_fail(err, st, "%s: frame is %lldx%lld, which the model cannot take: %s", frame, (long long)given->width,
              (long long)given->height, why);
    else fv_fail(err, st, "%s: the model cannot take this frame's inputs: %s", frame, why);
  }
  fv_storage *choice = NULL;
  int quantized = lower && (p->mode == FV_MODE_INT8 || p->mode == FV_MODE_MIXED);
  if (!st && quantized && p->ranges_from) {
    if (p->ranges_from->num_tensors != g->num_tensors)
      return fv_fail(err, FV_ERR_ARG, "%s: ranges from a different graph", g->path);
    for (int t = 0; t < g->num_tensors; t++) g->tensors[t].q = p->ranges_from->tensors[t].q;
  } else if (!st && quantized) {
    fv_fvq_info info;
    if (!p->qparams) return fv_fail(err, FV_ERR_ARG, "%s: --precision int8 and mixed need --qparams FILE.fvq", g->path);
    choice = calloc((size_t)g->num_nodes + 1, sizeof *choice);
    for (int n = 0; choice && n < g->num_nodes; n++) choice[n] = FV_STORE_S8;
    st = choice ? fv_fvq_read(p->qparams, g, &info, choice, err) : fv_fail(err, FV_ERR_NOMEM, "out of memory");
    if (!st && p->mode == FV_MODE_MIXED && !info.mixed)
      st = fv_fail(err, FV_ERR_ARG, "%s: records no mixed-precision choice (calibrate with --budget-psnr)", p->qparams);
  }
  if (!st) {
    fv_graph_set_precision(g, p->mode, p->choice ? p->choice : choice);
    if (quantized) st = fv_graph_lower_s8(g, err);
  }
  free(choice);
  m->shaped = !st;
  return st;
}

/* The graph stage of the compile pipeline, then the interpreter on it. */
static fv_status prepare(fv_host_model *m, const fv_bind *given, const fv_run_precision *p, const char *frame,
                         fv_error *err) {
  fv_status st = fv_host_model_shape(m, given, p, frame, 1, err);
  if (!st) st = fv_interp_init(&m->interp, &m->graph, p->acc, err);
  /* the scalar reference kernels, for checking the optimized ones (docs/numerics.md) */
  if (!st) m->interp.reference_kernels = getenv("FOVEA_REFERENCE_KERNELS") != NULL;
  m->prepared = !st;
  return st;
}

fv_status fv_host_model_prepare_as(fv_host_model *m, const fv_bind *bind, const fv_run_precision *p, fv_error *err) {
  return prepare(m, bind, p, NULL, err);
}

fv_status fv_host_model_prepare_frame(fv_host_model *m, const fv_bind *bind, const fv_run_precision *p, const char *frame,
                                      fv_error *err) {
  return prepare(m, bind, p, frame, err);
}

int fv_host_model_is_state_output(const fv_host_model *m, int tensor) {
  for (int i = 0; i < m->graph.num_states; i++)
    if (m->graph.states[i].output == tensor) return 1;
  return 0;
}

int fv_host_model_is_state_input(const fv_host_model *m, int tensor) {
  for (int i = 0; i < m->graph.num_states; i++)
    if (m->graph.states[i].input == tensor) return 1;
  return 0;
}

void fv_host_model_carry_state(fv_host_model *m) { fv_interp_carry_state(&m->interp); }

void fv_host_model_reset_state(fv_host_model *m) { fv_interp_reset_state(&m->interp); }

fv_status fv_host_model_bind_frame(fv_host_model *m, const char *path, const fv_exr_image *img, fv_error *err) {
  for (int i = 0; i < m->num_inputs; i++) {
    const fv_binding *b = &m->inputs[i];
    const fv_tensor *t = &m->graph.tensors[b->tensor];
    float *dst = fv_interp_buffer(&m->interp, b->tensor);
    if (fv_host_model_is_state_input(m, b->tensor)) continue;
    if (b->attr[0]) {
      double v;
      /* fovea.focal_px may be derived from the camera and the frame's width */
      fv_status st = !strcmp(b->attr, "fovea.focal_px") ? fv_exr_focal_px(img, path, &v, err)
                                                        : fv_exr_float_attr(img, path, b->attr, &v, err);
      if (st) return st;
      for (int64_t k = 0; k < fv_tensor_count(t); k++) dst[k] = (float)v;
      continue;
    }
    if (!b->num_channels)
      return fv_fail(err, FV_ERR_ARG, "%s: input \"%s\" is not bound to EXR layers; give it with --input", m->graph.path, t->name);
    int64_t d[4];
    fv_tensor_dims4(t, d);
    const int pad = fv_host_model_is_frame_tensor(m, b->tensor);  /* and the frame is the one prepared for */
    if (d[1] != b->num_channels || (pad ? img->height != m->win.frame_h || img->width != m->win.frame_w
                                        : d[2] != img->height || d[3] != img->width))
      return fv_fail(err, FV_ERR_SHAPE, "%s: frame is %dx%d, input \"%s\" needs %lldx%lld with %lld channels", path,
                     img->width, img->height, t->name, (long long)(pad ? m->win.frame_w : d[3]),
                     (long long)(pad ? m->win.frame_h : d[2]), (long long)d[1]);
    size_t plane = (size_t)d[2] * d[3];
    for (int c = 0; c < b->num_channels; c++) {
      int k = fv_exr_find_channel(img, b->channels[c]);
      if (k < 0) return fv_fail(err, FV_ERR_FORMAT, "%s: no channel \"%s\" (input \"%s\" needs it)", path, b->channels[c], t->name);
      if (pad) fv_window_gather(&m->win, 1, img->planes[k], dst + c * plane);
      else memcpy(dst + c * plane, img->planes[k], plane * sizeof(float));
    }
  }
  return FV_OK;
}

fv_status fv_host_model_bind_inputs(fv_host_model *m, int n, char *const *specs, const fv_run_precision *p,
                                    const char *frame, fv_error *err) {
  enum { MAX = 32 };
  fv_array arrays[MAX] = {0};
  const char *names[MAX], *files[MAX];
  char name_buf[MAX][256];
  int64_t shapes[MAX][4];
  fv_status st = n > MAX ? fv_fail(err, FV_ERR_ARG, "%d inputs given: at most %d", n, MAX) : FV_OK;
  int read = 0;
  for (; !st && read < n; read++) {
    const char *eq = strchr(specs[read], '=');
    if (!eq || eq == specs[read] || (size_t)(eq - specs[read]) >= sizeof name_buf[read]) {
      st = fv_fail(err, FV_ERR_ARG, "--input %s: expected NAME=FILE.npy", specs[read]);
      break;
    }
    snprintf(name_buf[read], sizeof name_buf[read], "%.*s", (int)(eq - specs[read]), specs[read]);
    names[read] = name_buf[read];
    files[read] = eq + 1;
    int t = fv_graph_find_tensor(&m->graph, names[read]), is_input = 0;
    /* an integer input becomes a constant on the first binding and leaves the graph's inputs */
    int integer = t >= 0 && m->graph.tensors[t].dtype == FV_DTYPE_INT64;
    for (int k = 0; k < m->graph.num_inputs; k++) is_input |= m->graph.inputs[k] == t;
    for (int k = 0; k < read; k++)
      if (!strcmp(names[k], names[read])) st = fv_fail(err, FV_ERR_ARG, "--input %s: given twice", names[read]);
    if (!st && !is_input && !integer) st = fv_fail(err, FV_ERR_ARG, "%s: model has no input \"%s\"", m->graph.path, names[read]);
    if (!st) st = fv_npy_read(files[read], &arrays[read], err);
    if (!st && arrays[read].rank > 4) st = fv_fail(err, FV_ERR_SHAPE, "%s: rank %d (at most 4)", files[read], arrays[read].rank);
    for (int d = 0; !st && d < 4; d++) {
      int j = d - (4 - arrays[read].rank);
      shapes[read][d] = j >= 0 ? arrays[read].dims[j] : 1;
    }
    if (!st && integer) st = fv_host_model_bind_integer(m, t, &arrays[read], files[read], err);
  }
  fv_bind bind = {.num_shapes = n, .shape_names = names, .shapes = (const int64_t(*)[4])shapes};
  if (!st && !m->prepared) st = frame ? fv_host_model_prepare_frame(m, &bind, p, frame, err) : fv_host_model_prepare_as(m, &bind, p, err);
  for (int k = 0; !st && k < m->graph.num_inputs; k++) {
    int t = m->graph.inputs[k], given = -1;
    for (int i = 0; i < n; i++)
      if (!strcmp(names[i], m->graph.tensors[t].name)) given = i;
    if (given < 0) {
      if (fv_host_model_is_state_input(m, t)) continue;  /* starts at zero, or carries the last frame's */
      st = fv_fail(err, FV_ERR_ARG, "%s: input \"%s\" not given (use --input %s=FILE.npy)", m->graph.path,
                   m->graph.tensors[t].name, m->graph.tensors[t].name);
    } else if ((int64_t)fv_array_count(&arrays[given]) != fv_host_model_input_count(m, t)) {  /* the frame's size */
      st = fv_fail(err, FV_ERR_SHAPE, "%s: input \"%s\": %zu values, the model needs %lld", files[given], names[given],
                   fv_array_count(&arrays[given]), (long long)fv_host_model_input_count(m, t));
    } else {
      st = fv_host_model_write_input(m, t, arrays[given].data, err);  /* padded to the model's size multiple */
    }
  }
  for (int k = 0; k < read && k < MAX; k++) fv_array_free(&arrays[k]);
  return st;
}

fv_status fv_host_model_bind_npy_frame(fv_host_model *m, const char *dir, const fv_run_precision *p, fv_error *err) {
  char bufs[32][4600], *specs[32];
  int n = 0;
  for (int i = 0; i < m->graph.num_inputs && n < 32; i++) {
    int t = m->graph.inputs[i];
    if (fv_host_model_is_state_input(m, t)) continue;
    snprintf(bufs[n], sizeof bufs[n], "%s=%s/%s.npy", m->graph.tensors[t].name, dir, m->graph.tensors[t].name);
    specs[n] = bufs[n];
    n++;
  }
  return fv_host_model_bind_inputs(m, n, specs, p, dir, err);
}

fv_status fv_host_model_bind_any(fv_host_model *m, const char *path, const fv_exr_image *img, const fv_run_precision *p,
                                 fv_error *err) {
  if (!img) return fv_host_model_bind_npy_frame(m, path, p, err);
  if (!m->prepared) {
    fv_bind bind = {.height = img->height, .width = img->width};
    fv_status st = fv_host_model_prepare_frame(m, &bind, p, path, err);
    if (st) return st;
  }
  return fv_host_model_bind_frame(m, path, img, err);
}

enum { MAX_OUT_ATTRS = 128 };

/* The output frame's header when the metadata has fovea.output_attrs (a comma
 * list of metadata keys with numeric values): the listed keys with their
 * values, and the input frame's other fovea.* float attributes.  Without it
 * the header is empty. */
static fv_status output_attrs(const fv_host_model *m, const fv_exr_image *src, fv_exr_write_options *opt,
                              const char **names, double *values, char (*keys)[128], fv_error *err) {
  const char *list = fv_graph_meta(&m->graph, "fovea.output_attrs");
  if (!list) return FV_OK;
  int own = 0;
  for (const char *p = list; *p; own++) {
    const char *comma = strchr(p, ',');
    size_t len = comma ? (size_t)(comma - p) : strlen(p);
    const char *v = NULL;
    char *end = NULL;
    if (len == 0 || len >= sizeof keys[0] || own == MAX_OUT_ATTRS / 2)
      return fv_fail(err, FV_ERR_FORMAT, "%s: metadata fovea.output_attrs: bad key list \"%s\"", m->graph.path, list);
    memcpy(keys[own], p, len);
    keys[own][len] = 0;
    if (!(v = fv_graph_meta(&m->graph, keys[own])) || (values[own] = strtod(v, &end), end == v || *end))
      return fv_fail(err, FV_ERR_FORMAT, "%s: metadata %s (listed in fovea.output_attrs) is not a number", m->graph.path, keys[own]);
    names[own] = keys[own];
    p += len + (comma ? 1 : 0);
  }
  int n = own;
  for (int i = 0; src && i < src->num_float_attrs && n < MAX_OUT_ATTRS; i++) {
    const char *nm = src->float_attr_names[i];
    int listed = 0;
    for (int k = 0; k < own && !listed; k++) listed = !strcmp(nm, names[k]);
    if (listed || strncmp(nm, "fovea.", 6)) continue;
    names[n] = nm;
    values[n++] = src->float_attr_values[i];
  }
  opt->num_float_attrs = n;
  opt->float_attr_names = names;
  opt->float_attr_values = values;
  return FV_OK;
}

fv_status fv_host_model_write_frame(fv_host_model *m, const char *path, const fv_exr_image *src, fv_error *err) {
  const char *names[64];
  const float *planes[64];
  fv_array arrays[32] = {0};
  int n = 0, width = 0, height = 0, num_arrays = 0;
  fv_status st = FV_OK;
  for (int i = 0; !st && i < m->num_outputs; i++) {
    const fv_binding *b = &m->outputs[i];
    if (!b->num_channels) continue;
    const fv_tensor *t = &m->graph.tensors[b->tensor];
    fv_array *a = &arrays[num_arrays];
    if (!fv_interp_buffer(&m->interp, b->tensor))
      st = fv_fail(err, FV_ERR_ARG, "%s: output \"%s\" is not float", m->graph.path, t->name);
    else if (!(st = fv_host_model_read(m, b->tensor, a, err))) num_arrays++;  /* cropped to the frame */
    if (st) break;
    int64_t d[4] = {1, 1, 1, 1};
    for (int j = 0; j < a->rank && j < 4; j++) d[4 - a->rank + j] = a->dims[j];
    if (a->rank > 4 || d[1] != b->num_channels || (width && (d[3] != width || d[2] != height)) || n + b->num_channels > 64) {
      st = fv_fail(err, FV_ERR_SHAPE, "%s: output \"%s\" does not fit its binding", m->graph.path, t->name);
      break;
    }
    width = (int)d[3], height = (int)d[2];
    for (int c = 0; c < b->num_channels; c++) {
      names[n] = b->channels[c];
      planes[n++] = a->data + (size_t)c * width * height;
    }
  }
  if (!st && !n) st = fv_fail(err, FV_ERR_ARG, "%s: no output is bound to EXR layers", m->graph.path);
  const char *attr_names[MAX_OUT_ATTRS];
  double attr_values[MAX_OUT_ATTRS];
  char attr_keys[MAX_OUT_ATTRS / 2][128];
  fv_exr_write_options opt = {0};
  if (!st) st = output_attrs(m, src, &opt, attr_names, attr_values, attr_keys, err);
  if (!st) st = fv_exr_write(path, width, height, n, names, planes, &opt, err);
  for (int i = 0; i < num_arrays; i++) fv_array_free(&arrays[i]);
  return st;
}

int fv_host_model_is_frame_tensor(const fv_host_model *m, int t) {
  if (!m->padded || m->graph.tensors[t].rank < 2 || fv_host_model_is_state_input(m, t) || fv_host_model_is_state_output(m, t)) return 0;
  int64_t d[4];
  fv_tensor_dims4(&m->graph.tensors[t], d);
  return d[2] == m->win.h && d[3] == m->win.w;
}

int64_t fv_host_model_input_count(const fv_host_model *m, int t) {
  const fv_tensor *ts = &m->graph.tensors[t];
  if (!fv_host_model_is_frame_tensor(m, t)) return fv_tensor_count(ts);
  int64_t d[4];
  fv_tensor_dims4(ts, d);
  return d[0] * d[1] * m->win.frame_h * m->win.frame_w;
}

fv_status fv_host_model_write_input(fv_host_model *m, int t, const float *data, fv_error *err) {
  if (!fv_host_model_is_frame_tensor(m, t)) {
    fv_interp_write(&m->interp, t, data);
    return FV_OK;
  }
  int64_t d[4];
  fv_tensor_dims4(&m->graph.tensors[t], d);
  float *dst = fv_interp_buffer(&m->interp, t), *tmp = NULL;
  if (!dst && !(dst = tmp = malloc((size_t)fv_tensor_count(&m->graph.tensors[t]) * sizeof *dst)))
    return fv_fail(err, FV_ERR_NOMEM, "%s: out of memory", m->graph.path);
  fv_window_gather(&m->win, (int)(d[0] * d[1]), data, dst);
  if (tmp) fv_interp_write(&m->interp, t, tmp);
  free(tmp);
  return FV_OK;
}

fv_status fv_host_model_read(fv_host_model *m, int t, fv_array *a, fv_error *err) {
  const fv_tensor *ts = &m->graph.tensors[t];
  const fv_window *w = &m->win;  /* a window that is the whole frame needs no crop */
  const int crop = fv_host_model_is_frame_tensor(m, t) && (w->x0 || w->y0 || w->w != w->frame_w || w->h != w->frame_h);
  size_t n = (size_t)fv_tensor_count(ts);
  memset(a, 0, sizeof *a);
  a->rank = ts->rank;
  memcpy(a->dims, ts->dims, sizeof(int64_t) * (size_t)ts->rank);
  float *full = malloc((n ? n : 1) * sizeof *full);
  if (!full) return fv_fail(err, FV_ERR_NOMEM, "%s: out of memory", m->graph.path);
  fv_interp_read(&m->interp, t, full);
  if (!crop) {
    a->data = full;
    return FV_OK;
  }
  a->dims[ts->rank - 2] = m->win.frame_h, a->dims[ts->rank - 1] = m->win.frame_w;
  int64_t d[4];
  fv_tensor_dims4(ts, d);
  a->data = malloc((size_t)(d[0] * d[1] * m->win.frame_h * m->win.frame_w) * sizeof *a->data + 1);
  if (a->data) fv_window_scatter(&m->win, (int)(d[0] * d[1]), full, a->data, 0, 0, m->win.frame_w, m->win.frame_h);
  free(full);
  return a->data ? FV_OK : fv_fail(err, FV_ERR_NOMEM, "%s: out of memory", m->graph.path);
}

void fv_host_model_free(fv_host_model *m) {
  if (m->prepared) fv_interp_free(&m->interp);
  fv_graph_free(&m->graph);
  memset(m, 0, sizeof *m);
}

fv_status fv_host_model_bind_integer(fv_host_model *m, int t, const fv_array *a, const char *file, fv_error *err) {
  const fv_tensor *ts = &m->graph.tensors[t];
  size_t count = fv_array_count(a);
  int64_t *v = malloc((count ? count : 1) * sizeof *v);
  if (!v) return fv_fail(err, FV_ERR_NOMEM, "%s: out of memory", file);
  fv_status st = FV_OK;
  for (size_t i = 0; i < count && !st; i++) {
    float f = a->data[i];
    if (f != floorf(f))  /* NaN too */
      st = fv_fail(err, FV_ERR_ARG, "%s: input \"%s\" is integer, value %zu is %g", file, ts->name, i, f);
    v[i] = f >= 0x1p63f ? INT64_MAX : f <= -0x1p63f ? INT64_MIN : (int64_t)f;  /* read as float32 */
  }
  if (!st && ts->data) {  /* bound by an earlier frame */
    if (fv_tensor_count(ts) != (int64_t)count || memcmp(ts->data, v, count * sizeof *v))
      st = fv_fail(err, FV_ERR_ARG, "%s: integer input \"%s\" differs from the first frame's", file, ts->name);
  } else if (!st) {
    st = fv_graph_set_input_value(&m->graph, t, a->rank, a->dims, v, err);
  }
  free(v);
  return st;
}
