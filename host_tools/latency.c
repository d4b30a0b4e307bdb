/* A model file's cost on a board, trace reading and the budgets file
 * (latency.h); the board model itself is codegen/board_cost.c. */
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "../codegen/lower_s8.h"
#include "../codegen/shape.h"
#include "commands.h"
#include "latency.h"
#include "io/fvq.h"
#include "model.h"

fv_status fv_cost_model_build(const char *model_path, const char *precision, const char *qparams, int64_t width,
                              int64_t height, const fv_board *b, int cores, fv_cost_model *m, fv_error *err) {
  memset(m, 0, sizeof *m);
  fv_precision_mode mode;
  if (!strcmp(precision, "int8")) mode = FV_MODE_INT8;
  else if (!strcmp(precision, "fp16")) mode = FV_MODE_FP16;
  else if (!strcmp(precision, "fp32")) mode = FV_MODE_FP32;
  else if (!strcmp(precision, "mixed")) mode = FV_MODE_MIXED;
  else return fv_fail(err, FV_ERR_ARG, "precision '%s': expected int8, fp16, fp32 or mixed", precision);
  if (mode == FV_MODE_MIXED && !qparams)
    return fv_fail(err, FV_ERR_ARG, "%s: --precision mixed needs --qparams FILE.fvq (the per-layer choice)", model_path);
  const char *base = strrchr(model_path, '/') ? strrchr(model_path, '/') + 1 : model_path;
  snprintf(m->model, sizeof m->model, "%s", base);
  char *dot = strrchr(m->model, '.');
  if (dot && !strcmp(dot, ".onnx")) *dot = 0;
  snprintf(m->precision, sizeof m->precision, "%s", precision);
  snprintf(m->board, sizeof m->board, "%s", b->name);
  m->width = width, m->height = height;
  m->cores = cores > 0 ? cores : b->cores;
  fv_cost_consts_for(b, &m->consts);
  fv_graph g;
  fv_status st = fv_onnx_load(model_path, &g, err);
  if (st) return st;
  fv_bind bind = {.height = height, .width = width};
  fv_storage *choice = NULL;
  int64_t multiple[2] = {1, 1};
  fv_host_size_multiple(model_path, &g, multiple);
  st = fv_graph_padded_size(&g, multiple, &bind.width, &bind.height, err);  /* costed as it runs, padded */
  if (!st) st = fv_graph_prepare(&g, &bind, err);
  if (!st && qparams && mode != FV_MODE_FP32 && mode != FV_MODE_FP16) {
    fv_fvq_info info;
    choice = calloc((size_t)g.num_nodes + 1, sizeof *choice);
    for (int n = 0; choice && n < g.num_nodes; n++) choice[n] = FV_STORE_S8;
    st = choice ? fv_fvq_read(qparams, &g, &info, choice, err) : fv_fail(err, FV_ERR_NOMEM, "out of memory");
    if (!st && mode == FV_MODE_MIXED && !info.mixed)
      st = fv_fail(err, FV_ERR_ARG, "%s: records no mixed-precision choice (calibrate with --budget-psnr)", qparams);
  }
  if (!st) {
    fv_graph_set_precision(&g, mode, mode == FV_MODE_MIXED ? choice : NULL);
    st = fv_graph_insert_conversions(&g, err);
  }
  if (!st) st = fv_board_cost_graph(&g, b, &m->consts, m->cores, m, err);
  free(choice);
  fv_graph_free(&g);
  if (st) fv_cost_model_free(m);
  return st;
}

/* ---- statistics ----------------------------------------------------------------- */

static int cmp_double(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return x < y ? -1 : x > y;
}

double fv_median(double *v, int n) {
  if (n <= 0) return 0.0;
  qsort(v, (size_t)n, sizeof *v, cmp_double);
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

double fv_p99(double *v, int n) {
  if (n <= 0) return 0.0;
  qsort(v, (size_t)n, sizeof *v, cmp_double);
  int k = (int)ceil(0.99 * n);  /* nearest rank */
  return v[(k < 1 ? 1 : k) - 1];
}

/* ---- files ---------------------------------------------------------------------- */

static char *read_file(const char *path, size_t max, size_t *len, fv_error *err) {
  FILE *f = fopen(path, "rb");
  if (!f) {
    fv_fail(err, FV_ERR_IO, "%s: cannot read: %s", path, strerror(errno));
    return NULL;
  }
  size_t cap = 1 << 16, n = 0;
  char *buf = malloc(cap);
  while (buf) {
    size_t got = fread(buf + n, 1, cap - 1 - n, f);
    n += got;
    if (got == 0) break;
    if (n == cap - 1) {
      if (cap > max) {
        free(buf), buf = NULL;
        fv_fail(err, FV_ERR_FORMAT, "%s: larger than %zu MiB", path, max >> 20);
        fclose(f);
        return NULL;
      }
      char *nb = realloc(buf, cap * 2);
      if (!nb) free(buf);
      buf = nb, cap *= 2;
    }
  }
  int bad = ferror(f);
  fclose(f);
  if (!buf) {
    fv_fail(err, FV_ERR_NOMEM, "%s: out of memory", path);
    return NULL;
  }
  if (bad) {
    free(buf);
    fv_fail(err, FV_ERR_IO, "%s: read error", path);
    return NULL;
  }
  buf[n] = 0;
  *len = n;
  return buf;
}

/* ---- a small JSON reader for traces --------------------------------------------- */

typedef struct jp {
  const char *s, *p, *end, *path;
  fv_error *err;
  int depth;
} jp;

static fv_status jfail(jp *j, const char *what) {
  int line = 1;
  for (const char *q = j->s; q < j->p; q++) line += *q == '\n';
  if (j->p >= j->end)
    return fv_fail(j->err, FV_ERR_FORMAT, "%s: not a JSON trace: unexpected end of file (line %d): %s", j->path, line, what);
  return fv_fail(j->err, FV_ERR_FORMAT, "%s: not a JSON trace: byte %ld (line %d): %s", j->path, (long)(j->p - j->s), line,
                 what);
}

static void jws(jp *j) {
  while (j->p < j->end && (*j->p == ' ' || *j->p == '\t' || *j->p == '\n' || *j->p == '\r')) j->p++;
}

static int jpeek(jp *j, char c) {
  jws(j);
  return j->p < j->end && *j->p == c;
}

static fv_status jexpect(jp *j, char c, const char *what) {
  if (!jpeek(j, c)) return jfail(j, what);
  j->p++;
  return FV_OK;
}

/* A string into buf (truncated to cap - 1; \uXXXX other than ASCII becomes '?'); buf may be NULL. */
static fv_status jstring(jp *j, char *buf, size_t cap) {
  if (!jpeek(j, '"')) return jfail(j, "expected a string");
  j->p++;
  size_t n = 0;
  while (j->p < j->end && *j->p != '"') {
    char ch = *j->p++;
    if ((unsigned char)ch < 0x20) return jfail(j, "control character in a string");
    if (ch == '\\') {
      if (j->p >= j->end) break;
      char e = *j->p++;
      switch (e) {
      case '"': case '\\': case '/': ch = e; break;
      case 'b': ch = '\b'; break;
      case 'f': ch = '\f'; break;
      case 'n': ch = '\n'; break;
      case 'r': ch = '\r'; break;
      case 't': ch = '\t'; break;
      case 'u': {
        unsigned v = 0;
        for (int i = 0; i < 4; i++, j->p++) {
          if (j->p >= j->end) return jfail(j, "truncated \\u escape");
          char h = *j->p;
          int d = h >= '0' && h <= '9' ? h - '0' : h >= 'a' && h <= 'f' ? h - 'a' + 10 : h >= 'A' && h <= 'F' ? h - 'A' + 10 : -1;
          if (d < 0) return jfail(j, "bad \\u escape");
          v = v * 16 + (unsigned)d;
        }
        ch = v < 0x80 && v >= 0x20 ? (char)v : '?';
        break;
      }
      default: j->p--; return jfail(j, "bad escape in a string");
      }
    }
    if (buf && n + 1 < cap) buf[n++] = ch;
  }
  if (j->p >= j->end) return jfail(j, "unterminated string");
  j->p++;
  if (buf && cap) buf[n] = 0;
  return FV_OK;
}

static fv_status jnumber(jp *j, double *v) {
  jws(j);
  const char *q = j->p;
  if (q < j->end && (*q == '-' || *q == '+')) q++;
  if (q >= j->end || !((*q >= '0' && *q <= '9') || *q == '.')) return jfail(j, "expected a number");
  char tmp[64];
  size_t n = 0;
  for (q = j->p; q < j->end && n + 1 < sizeof tmp && strchr("+-0123456789.eE", *q); q++) tmp[n++] = *q;
  tmp[n] = 0;
  char *e;
  errno = 0;
  double x = strtod(tmp, &e);
  if (e == tmp || *e || !isfinite(x)) return jfail(j, "malformed number");
  j->p += n;
  *v = x;
  return FV_OK;
}

static fv_status jskip(jp *j) {
  jws(j);
  if (j->p >= j->end) return jfail(j, "expected a value");
  char c = *j->p;
  if (c == '"') return jstring(j, NULL, 0);
  if (c == '{' || c == '[') {
    if (++j->depth > 64) return jfail(j, "nested too deeply");
    char close = c == '{' ? '}' : ']';
    j->p++;
    if (jpeek(j, close)) {
      j->p++, j->depth--;
      return FV_OK;
    }
    for (;;) {
      fv_status st;
      if (c == '{') {
        if ((st = jstring(j, NULL, 0)) || (st = jexpect(j, ':', "expected ':'"))) return st;
      }
      if ((st = jskip(j))) return st;
      if (jpeek(j, ',')) {
        j->p++;
        continue;
      }
      if ((st = jexpect(j, close, c == '{' ? "expected ',' or '}'" : "expected ',' or ']'"))) return st;
      j->depth--;
      return FV_OK;
    }
  }
  static const char *const lits[] = {"true", "false", "null"};
  for (int i = 0; i < 3; i++) {
    size_t n = strlen(lits[i]);
    if ((size_t)(j->end - j->p) >= n && !strncmp(j->p, lits[i], n)) {
      j->p += n;
      return FV_OK;
    }
  }
  double v;
  return jnumber(j, &v);
}

/* Iterates an object: calls fn(j, key, user) positioned at each value, which
 * must consume it. */
typedef fv_status (*jmember_fn)(jp *j, const char *key, void *user);
static fv_status jobject(jp *j, jmember_fn fn, void *user) {
  fv_status st = jexpect(j, '{', "expected '{'");
  if (st) return st;
  if (++j->depth > 64) return jfail(j, "nested too deeply");
  if (jpeek(j, '}')) {
    j->p++, j->depth--;
    return FV_OK;
  }
  for (;;) {
    char key[64];
    if ((st = jstring(j, key, sizeof key)) || (st = jexpect(j, ':', "expected ':'")) || (st = fn(j, key, user))) return st;
    if (jpeek(j, ',')) {
      j->p++;
      continue;
    }
    if ((st = jexpect(j, '}', "expected ',' or '}'"))) return st;
    j->depth--;
    return FV_OK;
  }
}

typedef struct tev {
  double ts, dur;
  int step;
} tev;

typedef struct tparse {
  char name[128], cat[32], ph[8];
  double ts, dur, step, macs;
  int has_ts, has_dur, has_step;
  /* collected */
  tev *frames, *layers;
  size_t num_frames, cap_frames, num_layers, cap_layers;
  fv_trace_layer *steps;
  int num_steps, cap_steps;
  char model[128], precision[32];
} tparse;

static fv_status arg_member(jp *j, const char *key, void *user) {
  tparse *t = user;
  if (!strcmp(key, "step")) return t->has_step = 1, jnumber(j, &t->step);
  if (!strcmp(key, "macs")) return jnumber(j, &t->macs);
  return jskip(j);
}

static fv_status event_member(jp *j, const char *key, void *user) {
  tparse *t = user;
  if (!strcmp(key, "name") && jpeek(j, '"')) return jstring(j, t->name, sizeof t->name);
  if (!strcmp(key, "cat") && jpeek(j, '"')) return jstring(j, t->cat, sizeof t->cat);
  if (!strcmp(key, "ph")) return jstring(j, t->ph, sizeof t->ph);
  if (!strcmp(key, "ts")) return t->has_ts = 1, jnumber(j, &t->ts);
  if (!strcmp(key, "dur")) return t->has_dur = 1, jnumber(j, &t->dur);
  if (!strcmp(key, "args") && jpeek(j, '{')) return jobject(j, arg_member, t);
  return jskip(j);
}

static int push(tev **a, size_t *n, size_t *cap, tev v) {
  if (*n == *cap) {
    size_t nc = *cap ? *cap * 2 : 1024;
    tev *na = realloc(*a, nc * sizeof *na);
    if (!na) return -1;
    *a = na, *cap = nc;
  }
  (*a)[(*n)++] = v;
  return 0;
}

static fv_status one_event(jp *j, tparse *t) {
  t->name[0] = t->cat[0] = t->ph[0] = 0;
  t->has_ts = t->has_dur = t->has_step = 0;
  t->macs = 0;
  const char *at = j->p;
  fv_status st = jobject(j, event_member, t);
  if (st) return st;
  if (strcmp(t->ph, "X")) return FV_OK;  /* metadata, instants, counters: not ours */
  int frame = !strcmp(t->cat, "frame");
  if (!frame && !t->has_step) return FV_OK;
  if (!t->has_ts || !t->has_dur || t->dur < 0) {
    j->p = at;
    return jfail(j, "a complete (\"X\") slice without ts and dur");
  }
  if (frame) {
    if (push(&t->frames, &t->num_frames, &t->cap_frames, (tev){t->ts, t->dur, -1}))
      return fv_fail(j->err, FV_ERR_NOMEM, "%s: out of memory", j->path);
    return FV_OK;
  }
  if (t->step < 0 || t->step > 1e6 || t->step != floor(t->step)) {
    j->p = at;
    return jfail(j, "args.step is not a layer index");
  }
  /* converted to long long below: a value out of its range is undefined
   * behaviour, not merely a wrong count (jnumber already refused non-finite) */
  if (t->macs < 0 || t->macs >= 0x1p62 || t->macs != floor(t->macs)) {
    j->p = at;
    return jfail(j, "args.macs is not a count of MACs");
  }
  int s = (int)t->step;
  if (s >= t->cap_steps) {
    int nc = t->cap_steps ? t->cap_steps : 64;
    while (nc <= s) nc *= 2;
    fv_trace_layer *ns = realloc(t->steps, (size_t)nc * sizeof *ns);
    if (!ns) return fv_fail(j->err, FV_ERR_NOMEM, "%s: out of memory", j->path);
    memset(ns + t->cap_steps, 0, (size_t)(nc - t->cap_steps) * sizeof *ns);
    for (int k = t->cap_steps; k < nc; k++) ns[k].step = -1;
    t->steps = ns, t->cap_steps = nc;
  }
  if (s >= t->num_steps) t->num_steps = s + 1;
  fv_trace_layer *l = &t->steps[s];
  if (l->step < 0) {
    l->step = s;
    snprintf(l->name, sizeof l->name, "%s", t->name);
    snprintf(l->op, sizeof l->op, "%s", t->cat);
    l->macs = (long long)t->macs;
  }
  if (push(&t->layers, &t->num_layers, &t->cap_layers, (tev){t->ts, t->dur, s}))
    return fv_fail(j->err, FV_ERR_NOMEM, "%s: out of memory", j->path);
  return FV_OK;
}

static fv_status jevents(jp *j, tparse *t) {
  fv_status st = jexpect(j, '[', "expected the traceEvents array");
  if (st) return st;
  if (jpeek(j, ']')) return j->p++, FV_OK;
  for (;;) {
    if (!jpeek(j, '{')) return jfail(j, "expected an event object");
    if ((st = one_event(j, t))) return st;
    if (jpeek(j, ',')) {
      j->p++;
      continue;
    }
    return jexpect(j, ']', "expected ',' or ']'");
  }
}

static fv_status other_member(jp *j, const char *key, void *user) {
  tparse *t = user;
  if (!strcmp(key, "model") && jpeek(j, '"')) return jstring(j, t->model, sizeof t->model);
  if (!strcmp(key, "precision") && jpeek(j, '"')) return jstring(j, t->precision, sizeof t->precision);
  return jskip(j);
}

typedef struct top_state {
  tparse *t;
  int has_events;
} top_state;

static fv_status top_member(jp *j, const char *key, void *user) {
  top_state *ts = user;
  if (!strcmp(key, "traceEvents")) return ts->has_events = 1, jevents(j, ts->t);
  if (!strcmp(key, "otherData") && jpeek(j, '{')) return jobject(j, other_member, ts->t);
  return jskip(j);
}

static int cmp_ts(const void *a, const void *b) {
  const tev *x = a, *y = b;
  return x->ts < y->ts ? -1 : x->ts > y->ts;
}

typedef struct near_frame {
  double d;
  int f;
} near_frame;

static int by_distance(const void *a, const void *b) {
  const near_frame *x = a, *y = b;
  if (x->d != y->d) return x->d < y->d ? -1 : 1;
  return x->f - y->f;
}

static fv_status trace_stats(tparse *p, int frames_skip, fv_trace *t, fv_error *err) {
  if (p->num_frames) qsort(p->frames, p->num_frames, sizeof *p->frames, cmp_ts);
  t->frames_total = (int)p->num_frames;
  if (!p->num_frames) return fv_fail(err, FV_ERR_FORMAT, "%s: no frame slices (\"X\" events of cat \"frame\"): not a model_run_profile trace", t->path);
  if (!p->num_steps) return fv_fail(err, FV_ERR_FORMAT, "%s: no layer slices (\"X\" events with args.step): not a model_run_profile trace", t->path);
  if (frames_skip >= t->frames_total)
    return fv_fail(err, FV_ERR_ARG, "%s: --frames-skip %d leaves no frames (the trace has %d)", t->path, frames_skip,
                   t->frames_total);
  int nf = t->frames_total - frames_skip, ns = p->num_steps;
  if ((double)nf * (double)ns > (double)(1 << 27))
    return fv_fail(err, FV_ERR_FORMAT, "%s: %d frames x %d layers: too large a trace", t->path, nf, ns);
  t->frames_skipped = frames_skip;
  t->num_frames = nf;
  double *per = calloc((size_t)nf * (size_t)ns + 1, sizeof *per), *tmp = malloc(((size_t)nf + 1) * sizeof *tmp);
  t->frame_ms = malloc(((size_t)nf + 1) * sizeof *t->frame_ms);
  t->layers = calloc((size_t)ns + 1, sizeof *t->layers);
  if (!per || !tmp || !t->frame_ms || !t->layers) {
    free(per), free(tmp);
    return fv_fail(err, FV_ERR_NOMEM, "%s: out of memory", t->path);
  }
  for (size_t e = 0; e < p->num_layers; e++) {
    const tev *ev = &p->layers[e];
    /* the last frame starting at or before the layer, which must contain it
     * (ts and dur are printed to 1 ns: allow that rounding) */
    size_t lo = 0, hi = p->num_frames;
    while (hi - lo > 1) {
      size_t mid = (lo + hi) / 2;
      if (p->frames[mid].ts <= ev->ts + 0.002) lo = mid;
      else hi = mid;
    }
    const tev *fr = &p->frames[lo];
    if (fr->ts > ev->ts + 0.002 || ev->ts + ev->dur > fr->ts + fr->dur + 0.004) {
      t->outside_events++;
      continue;
    }
    if ((int)lo < frames_skip) continue;
    per[(lo - (size_t)frames_skip) * (size_t)ns + (size_t)ev->step] += ev->dur * 1e-3;
  }
  for (int f = 0; f < nf; f++) t->frame_ms[f] = p->frames[f + frames_skip].dur * 1e-3;
  for (int f = 0; f < nf; f++) tmp[f] = t->frame_ms[f];
  t->frame_median_ms = fv_median(tmp, nf);
  t->frame_p99_ms = fv_p99(tmp, nf);
  t->frame_min_ms = tmp[0], t->frame_max_ms = tmp[nf - 1];
  for (int s = 0; s < ns; s++) {
    if (p->steps[s].step < 0) continue;
    fv_trace_layer *l = &t->layers[t->num_layers++];
    *l = p->steps[s];
    double sum = 0;
    for (int f = 0; f < nf; f++) tmp[f] = per[(size_t)f * (size_t)ns + (size_t)s], sum += tmp[f];
    l->mean_ms = sum / nf;
    l->median_ms = fv_median(tmp, nf);
    l->p99_ms = fv_p99(tmp, nf);
    l->min_ms = tmp[0], l->max_ms = tmp[nf - 1];
    t->layers_sum_ms += l->median_ms;
  }
  /* the median frame's layers: medians of parts do not add up to the median of
   * the whole (a busy machine's interruptions hit a different layer in each
   * frame), so the table's share column decomposes the frames nearest the
   * median frame instead */
  near_frame *near = malloc(((size_t)nf + 1) * sizeof *near);
  if (near) {
    for (int f = 0; f < nf; f++) near[f] = (near_frame){fabs(t->frame_ms[f] - t->frame_median_ms), f};
    qsort(near, (size_t)nf, sizeof *near, by_distance);
    /* a fifth of the frames, as many on each side of the median: with an even
     * count both middle frames (the median is their mean) */
    int k = (nf + 4) / 5;
    if ((nf - k) % 2) k++;
    if (k > nf) k = nf;
    t->typical_frames = k;
    for (int i = 0; i < t->num_layers; i++) {
      double sum = 0;
      for (int q = 0; q < k; q++) sum += per[(size_t)near[q].f * (size_t)ns + (size_t)t->layers[i].step];
      t->layers[i].typical_ms = sum / k;
      t->typical_sum_ms += t->layers[i].typical_ms;
    }
    free(near);
  }
  for (int f = 0; f < nf; f++) {
    double sum = 0;
    for (int s = 0; s < ns; s++) sum += per[(size_t)f * (size_t)ns + (size_t)s];
    tmp[f] = t->frame_ms[f] > 0 ? sum / t->frame_ms[f] : 1.0;
  }
  t->covered_median = fv_median(tmp, nf);
  /* interruptions: a layer slice far above its median (preemption on a busy
   * or shared CPU lands in one layer of a frame) */
  double *med = calloc((size_t)ns + 1, sizeof *med);
  if (med) {
    for (int i = 0; i < t->num_layers; i++) med[t->layers[i].step] = t->layers[i].median_ms;
    for (int f = 0; f < nf; f++) {
      int hit = 0;
      for (int s = 0; s < ns; s++) {
        double x = per[(size_t)f * (size_t)ns + (size_t)s];
        hit |= x > 3.0 * med[s] && x > med[s] + 0.5;
      }
      t->frames_interrupted += hit;
      tmp[f] = t->frame_ms[f] - t->layers_sum_ms;
    }
    t->excess_median_ms = fv_median(tmp, nf);
    free(med);
  }
  free(per);
  free(tmp);
  return FV_OK;
}

fv_status fv_trace_load(const char *path, int frames_skip, fv_trace *t, fv_error *err) {
  memset(t, 0, sizeof *t);
  snprintf(t->path, sizeof t->path, "%s", path);
  size_t len;
  char *text = read_file(path, (size_t)1 << 30, &len, err);
  if (!text) return err ? err->status : FV_ERR_IO;
  tparse p;
  memset(&p, 0, sizeof p);
  jp j = {text, text, text + len, path, err, 0};
  fv_status st = FV_OK;
  jws(&j);
  if (j.p >= j.end) st = fv_fail(err, FV_ERR_FORMAT, "%s: empty file: not a JSON trace", path);
  else if (*j.p == '[') st = jevents(&j, &p);
  else if (*j.p == '{') {
    top_state ts = {&p, 0};
    st = jobject(&j, top_member, &ts);
    if (!st && !ts.has_events) st = fv_fail(err, FV_ERR_FORMAT, "%s: no traceEvents array: not a Chrome trace", path);
  } else st = jfail(&j, "expected '{' or '['");
  if (!st) {
    jws(&j);
    if (j.p < j.end) st = jfail(&j, "text after the end of the trace");
  }
  if (!st) {
    snprintf(t->model, sizeof t->model, "%s", p.model);
    snprintf(t->precision, sizeof t->precision, "%s", p.precision);
    st = trace_stats(&p, frames_skip < 0 ? 0 : frames_skip, t, err);
  }
  free(p.frames);
  free(p.layers);
  free(p.steps);
  free(text);
  if (st) fv_trace_free(t);
  return st;
}

void fv_trace_free(fv_trace *t) {
  free(t->frame_ms);
  free(t->layers);
  t->frame_ms = NULL;
  t->layers = NULL;
  t->num_layers = 0;
}

/* ---- budgets -------------------------------------------------------------------- */

static int valid_word(const char *s) {
  if (!*s) return 0;
  for (; *s; s++)
    if (!((*s >= 'a' && *s <= 'z') || (*s >= 'A' && *s <= 'Z') || (*s >= '0' && *s <= '9') || *s == '_' || *s == '-' ||
          *s == '.'))
      return 0;
  return 1;
}

fv_status fv_budgets_load(const char *path, fv_budgets *b, fv_error *err) {
  memset(b, 0, sizeof *b);
  snprintf(b->path, sizeof b->path, "%s", path);
  size_t len;
  char *text = read_file(path, (size_t)16 << 20, &len, err);
  if (!text) return err ? err->status : FV_ERR_IO;
  fv_status st = FV_OK;
  int line_no = 0, cap = 0;
  if (memchr(text, 0, len)) st = fv_fail(err, FV_ERR_FORMAT, "%s: NUL byte: not a text file", path);
  for (const char *at = text; !st && at < text + len; at = strchr(at, '\n') ? strchr(at, '\n') + 1 : text + len) {
    line_no++;
    const char *eol = strchr(at, '\n');
    size_t n_chars = eol ? (size_t)(eol - at) : strlen(at);
    char line[1024];
    if (n_chars >= sizeof line) {
      st = fv_fail(err, FV_ERR_FORMAT, "%s:%d: line longer than %zu characters", path, line_no, sizeof line - 1);
      continue;
    }
    memcpy(line, at, n_chars);
    line[n_chars] = 0;
    char *hash = strchr(line, '#');
    if (hash) *hash = 0;
    char *tok[8], *save = NULL;
    int n = 0;
    for (char *w = strtok_r(line, " \t\r", &save); w; w = strtok_r(NULL, " \t\r", &save))
      if (n < 8) tok[n++] = w;
      else n = 9;
    if (!n) continue;
    if (!strcmp(tok[0], "version")) {
      char *e = NULL;
      long v = n == 2 ? strtol(tok[1], &e, 10) : 0;
      if (n != 2 || *e || v < 1) st = fv_fail(err, FV_ERR_FORMAT, "%s:%d: expected 'version 1'", path, line_no);
      else if (b->version) st = fv_fail(err, FV_ERR_FORMAT, "%s:%d: a second version line", path, line_no);
      else if (v != 1)
        st = fv_fail(err, FV_ERR_FORMAT, "%s:%d: version %ld: this fovea reads version 1", path, line_no, v);
      else b->version = 1;
      continue;
    }
    if (strcmp(tok[0], "budget")) {
      st = fv_fail(err, FV_ERR_FORMAT, "%s:%d: unknown key '%.40s' (expected version or budget)", path, line_no, tok[0]);
      continue;
    }
    if (!b->version) {
      st = fv_fail(err, FV_ERR_FORMAT, "%s:%d: 'budget' before the 'version 1' line", path, line_no);
      continue;
    }
    if (n != 6) {
      st = fv_fail(err, FV_ERR_FORMAT, "%s:%d: expected 'budget MODEL BOARD WxH PRECISION MS' (%d fields)", path, line_no,
                   n > 8 ? 9 : n);
      continue;
    }
    fv_budget x;
    memset(&x, 0, sizeof x);
    x.line = line_no;
    char *e;
    if (!valid_word(tok[1]) || strlen(tok[1]) >= sizeof x.model)
      st = fv_fail(err, FV_ERR_FORMAT, "%s:%d: model '%.64s': not a model name", path, line_no, tok[1]);
    else if (!valid_word(tok[2]) || strlen(tok[2]) >= sizeof x.board)
      st = fv_fail(err, FV_ERR_FORMAT, "%s:%d: board '%.64s': not a board name", path, line_no, tok[2]);
    else if (fv_parse_size(tok[3], &x.width, &x.height))
      st = fv_fail(err, FV_ERR_FORMAT, "%s:%d: size '%.32s': expected WxH, e.g. 1280x720", path, line_no, tok[3]);
    else if (fv_cost_prec_of_name(tok[4]) < 0 || strlen(tok[4]) >= sizeof x.precision ||
             (strcmp(tok[4], "int8") && strcmp(tok[4], "fp16") && strcmp(tok[4], "fp32") && strcmp(tok[4], "mixed")))
      st = fv_fail(err, FV_ERR_FORMAT, "%s:%d: precision '%.32s': expected int8, fp16, fp32 or mixed", path, line_no, tok[4]);
    else if ((errno = 0, x.ms = strtod(tok[5], &e), e == tok[5] || *e || errno || !isfinite(x.ms) || x.ms <= 0))
      st = fv_fail(err, FV_ERR_FORMAT, "%s:%d: budget '%.32s': expected a positive number of milliseconds", path, line_no,
                   tok[5]);
    if (st) continue;
    snprintf(x.model, sizeof x.model, "%s", tok[1]);
    snprintf(x.board, sizeof x.board, "%s", tok[2]);
    snprintf(x.precision, sizeof x.precision, "%s", tok[4]);
    const fv_budget *dup = fv_budgets_find(b, x.model, x.board, x.width, x.height, x.precision);
    if (dup) {
      st = fv_fail(err, FV_ERR_FORMAT, "%s:%d: a second budget for %s %s %lldx%lld %s (first on line %d)", path, line_no,
                   x.model, x.board, (long long)x.width, (long long)x.height, x.precision, dup->line);
      continue;
    }
    if (b->num == cap) {
      int nc = cap ? cap * 2 : 32;
      fv_budget *ni = realloc(b->items, (size_t)nc * sizeof *ni);
      if (!ni) {
        st = fv_fail(err, FV_ERR_NOMEM, "out of memory");
        continue;
      }
      b->items = ni, cap = nc;
    }
    b->items[b->num++] = x;
  }
  if (!st && !b->version) st = fv_fail(err, FV_ERR_FORMAT, "%s:1: no 'version 1' line", path);
  free(text);
  if (st) fv_budgets_free(b);
  return st;
}

void fv_budgets_free(fv_budgets *b) {
  free(b->items);
  b->items = NULL;
  b->num = 0;
}

const fv_budget *fv_budgets_find(const fv_budgets *b, const char *model, const char *board, int64_t w, int64_t h,
                                 const char *precision) {
  for (int i = 0; i < b->num; i++) {
    const fv_budget *x = &b->items[i];
    if (!strcmp(x->model, model) && !strcmp(x->board, board) && x->width == w && x->height == h &&
        !strcmp(x->precision, precision))
      return x;
  }
  return NULL;
}

fv_status fv_budgets_default_path(char *path, size_t size, fv_error *err) {
  const char *env = getenv("FOVEA_BUDGETS");
  if (env && *env) {
    snprintf(path, size, "%s", env);
    return FV_OK;
  }
  if (fv_find_repo_file("budgets/budgets.txt", path, size)) return FV_OK;
  return fv_fail(err, FV_ERR_IO, "no budgets file (looked at $FOVEA_BUDGETS, ./budgets/budgets.txt and above the binary; "
                                 "give --budgets FILE)");
}
