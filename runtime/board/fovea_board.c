/* fovea-board: runs the statically linked compiled model on camera frames
 * (V4L2) or on frames from files, drives a GPIO marker around each inference,
 * prints per-frame latency, writes outputs and a Chrome trace profile.
 *
 *   fovea-board [--model NAME] (--v4l2 /dev/videoN | --npy PATTERN | --raw DIR)
 *               [--gpio CHIP:LINE] [--frames N] [--profile trace.json] [--out DIR]
 *
 * Everything is allocated before the first frame; the frame loop only uses
 * memory set up at start-up (checked with mallinfo2 and printed at the end).
 * Exit codes and the recovery policy are documented in docs/target.md. */
#include <errno.h>
#include <fcntl.h>
#include <malloc.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "fovea/model.h"
#include "../platform/frame_convert.h"
#include "../platform/gpio_marker.h"
#include "../platform/npy_frame.h"
#include "../platform/v4l2_capture.h"

extern const fv_model fv_compiled_model;

enum {
  EXIT_USAGE = 1,          /* bad command line */
  EXIT_IO = 2,             /* model set-up, input file or output file */
  EXIT_CAPTURE_START = 3,  /* camera missing, not a capture device, format refused */
  EXIT_CAPTURE_LOST = 4,   /* timeouts / disconnects / stream errors beyond --retries */
  EXIT_GPIO = 5,           /* marker chip or line missing or busy */
  EXIT_INTERRUPTED = 6     /* SIGINT/SIGTERM: stopped cleanly, outputs so far kept */
};

#define MAX_IO 16          /* model inputs/outputs the runner binds */
#define MAX_BAD_IN_A_ROW 16 /* corrupt frames in a row before the stream counts as broken */

typedef enum { SRC_V4L2, SRC_NPY, SRC_RAW } source_kind;

typedef struct options {
  const char *model, *v4l2, *npy, *raw, *gpio, *profile, *out;
  long frames;             /* 0: until the source ends or a signal */
  fv_pixfmt format;
  int width, height;       /* 0: the model input's */
  unsigned buffers;
  int timeout_ms, retries, matrix, range, dump_raw, dump_input, info;
} options;

static volatile sig_atomic_t stop_requested;
static void on_signal(int sig) { (void)sig; stop_requested = 1; }

static char stdout_buf[8192];  /* static, so stdio never allocates one */

static int64_t now_ns(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (int64_t)ts.tv_sec * 1000000000 + ts.tv_nsec;
}

static double ms(int64_t ns) { return (double)ns / 1e6; }

static size_t heap_in_use(void) {
#if defined(__GLIBC__) && (__GLIBC__ > 2 || __GLIBC_MINOR__ >= 33)
  struct mallinfo2 mi = mallinfo2();
  return mi.uordblks + mi.hblkhd;
#else
  return 0;
#endif
}

static void usage(FILE *f) {
  fprintf(f,
          "usage: fovea-board [--model NAME] SOURCE [options]\n"
          "sources (one):\n"
          "  --v4l2 DEV          capture from a V4L2 device, e.g. /dev/video0\n"
          "  --npy PATTERN       frames from .npy files; PATTERN may hold one %%d (frame index)\n"
          "  --raw DIR           replay raw frames dumped by --dump-raw (host reference runs)\n"
          "options:\n"
          "  --model NAME        refuse to run unless the linked model is NAME\n"
          "  --info              describe the linked model and exit\n"
          "  --frames N          stop after N frames (default: until the source ends or SIGINT)\n"
          "  --gpio CHIP:LINE    marker line, high during each inference (CHIP: name, path, label, number;\n"
          "                      LINE: offset or name)\n"
          "  --profile FILE      Chrome trace (chrome://tracing, Perfetto) of every frame's stages\n"
          "  --out DIR           write each frame's outputs as DIR/out_NNNN_<name>.npy\n"
          "  --dump-raw          also write the captured bytes (DIR/raw_NNNN.npy, DIR/capture.txt)\n"
          "  --dump-input        also write the model's inputs as fed (DIR/in_NNNN/<name>.npy, a frame for fovea run)\n"
          "  --format F          YUYV (default), UYVY, NV12 or RGB24\n"
          "  --size WxH          capture size to ask for (default: the model input's)\n"
          "  --buffers N         mmap ring size, 2..%d (default 4)\n"
          "  --timeout-ms MS     wait for a frame at most MS (default 2000)\n"
          "  --retries N         reopen the device up to N times in a row (default 3)\n"
          "  --matrix 601|709    override the driver's YCbCr matrix\n"
          "  --range limited|full  override the driver's YCbCr range\n",
          FV_V4L2_MAX_BUFFERS);
}

static int parse_long(const char *s, long lo, long hi, long *out) {
  char *end;
  errno = 0;
  long v = strtol(s, &end, 10);
  if (errno || end == s || *end || v < lo || v > hi) return -1;
  *out = v;
  return 0;
}

static int parse_args(int argc, char **argv, options *o) {
  memset(o, 0, sizeof *o);
  o->format = FV_PIX_YUYV;
  o->buffers = 4;
  o->timeout_ms = 2000;
  o->retries = 3;
  o->matrix = o->range = -1;
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
    long n;
    int takes = 1;
    if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
      usage(stdout);
      exit(0);
    } else if (!strcmp(a, "--info")) o->info = 1, takes = 0;
    else if (!strcmp(a, "--dump-raw")) o->dump_raw = 1, takes = 0;
    else if (!strcmp(a, "--dump-input")) o->dump_input = 1, takes = 0;
    else if (!v) {
      fprintf(stderr, "fovea-board: %s needs a value (or is unknown)\n", a);
      return -1;
    } else if (!strcmp(a, "--model")) o->model = v;
    else if (!strcmp(a, "--v4l2")) o->v4l2 = v;
    else if (!strcmp(a, "--npy")) o->npy = v;
    else if (!strcmp(a, "--raw")) o->raw = v;
    else if (!strcmp(a, "--gpio")) o->gpio = v;
    else if (!strcmp(a, "--profile")) o->profile = v;
    else if (!strcmp(a, "--out")) o->out = v;
    else if (!strcmp(a, "--frames") && !parse_long(v, 0, 1L << 30, &n)) o->frames = n;
    else if (!strcmp(a, "--buffers") && !parse_long(v, 2, FV_V4L2_MAX_BUFFERS, &n)) o->buffers = (unsigned)n;
    else if (!strcmp(a, "--timeout-ms") && !parse_long(v, 1, 600000, &n)) o->timeout_ms = (int)n;
    else if (!strcmp(a, "--retries") && !parse_long(v, 0, 1000, &n)) o->retries = (int)n;
    else if (!strcmp(a, "--format") && !fv_pixfmt_parse(v, &o->format)) {
    } else if (!strcmp(a, "--size") && sscanf(v, "%dx%d", &o->width, &o->height) == 2 && o->width > 0 && o->height > 0) {
    } else if (!strcmp(a, "--matrix") && (!strcmp(v, "601") || !strcmp(v, "709"))) o->matrix = !strcmp(v, "709") ? FV_MATRIX_BT709 : FV_MATRIX_BT601;
    else if (!strcmp(a, "--range") && (!strcmp(v, "limited") || !strcmp(v, "full"))) o->range = !strcmp(v, "full") ? FV_RANGE_FULL : FV_RANGE_LIMITED;
    else {
      fprintf(stderr, "fovea-board: bad option or value: %s %s\n", a, v);
      return -1;
    }
    i += takes;
  }
  int sources = !!o->v4l2 + !!o->npy + !!o->raw;
  if (!o->info && sources != 1) {
    fprintf(stderr, "fovea-board: give exactly one of --v4l2, --npy, --raw (see --help)\n");
    return -1;
  }
  if (o->dump_input && !o->out) {
    fprintf(stderr, "fovea-board: --dump-input needs --out DIR\n");
    return -1;
  }
  if (o->dump_raw && (!o->out || !o->v4l2)) {
    fprintf(stderr, "fovea-board: --dump-raw needs --out DIR and --v4l2\n");
    return -1;
  }
  return 0;
}

/* ---- the model and its tensors -------------------------------------------- */

typedef struct tensor {
  const fv_model_io *io;
  float *data;
  size_t count;
} tensor;

typedef struct runner {
  const fv_model *m;
  void *context, *arena, *state;
  tensor in[MAX_IO], out[MAX_IO];
  int n_in, n_out;
} runner;

static void *alloc_aligned(size_t align, size_t size) {
  if (align < sizeof(void *)) align = sizeof(void *);
  size_t rounded = (size ? size : 1) + align - 1;
  rounded -= rounded % align;
  void *p = aligned_alloc(align, rounded);
  if (p) memset(p, 0, rounded);
  return p;
}

static int io_count(const fv_model_io *io, size_t *count) {
  size_t n = 1;
  for (int d = 0; d < 4; d++) {
    if (io->dims[d] <= 0 || n > SIZE_MAX / sizeof(float) / (size_t)io->dims[d]) return -1;
    n *= (size_t)io->dims[d];
  }
  *count = n;
  return 0;
}

static int bind_tensors(const fv_model_io *ios, int n, tensor *t, int *bound, size_t align) {
  *bound = 0;
  for (int i = 0; i < n; i++) {
    if (ios[i].is_state) continue;  /* kept inside the context */
    if (*bound == MAX_IO) {
      fprintf(stderr, "fovea-board: the model has more than %d inputs or outputs\n", MAX_IO);
      return -1;
    }
    tensor *x = &t[(*bound)++];
    x->io = &ios[i];
    if (io_count(x->io, &x->count) || !(x->data = alloc_aligned(align, x->count * sizeof(float)))) {
      fprintf(stderr, "fovea-board: tensor '%s': bad dims or out of memory\n", x->io->name);
      return -1;
    }
  }
  return 0;
}

static int runner_setup(runner *r, const fv_model *m) {
  memset(r, 0, sizeof *r);
  r->m = m;
  size_t align = m->align ? m->align : 16;
  if (align & (align - 1)) {
    fprintf(stderr, "fovea-board: model '%s' asks for alignment %zu, not a power of two\n", m->name, align);
    return -1;
  }
  r->context = alloc_aligned(align, m->context_size);
  r->arena = alloc_aligned(align, m->arena_size);
  r->state = alloc_aligned(align, m->state_size);
  if (!r->context || !r->arena || !r->state) {
    fprintf(stderr, "fovea-board: out of memory for model '%s' (context %zu, arena %zu, state %zu bytes)\n", m->name,
            m->context_size, m->arena_size, m->state_size);
    return -1;
  }
  if (bind_tensors(m->inputs, m->num_inputs, r->in, &r->n_in, align) ||
      bind_tensors(m->outputs, m->num_outputs, r->out, &r->n_out, align))
    return -1;
  if (r->n_in < 1 || r->n_out < 1) {
    fprintf(stderr, "fovea-board: model '%s' has no frame input or no output\n", m->name);
    return -1;
  }
  const int32_t *d = r->in[0].io->dims;
  if (d[0] != 1) {
    fprintf(stderr, "fovea-board: input '%s' has batch %d; the runner feeds batch 1\n", r->in[0].io->name, d[0]);
    return -1;
  }
  int rc = m->init(r->context, r->arena, r->state);
  if (rc) {
    fprintf(stderr, "fovea-board: model '%s': init failed (%d)\n", m->name, rc);
    return -1;
  }
  return 0;
}

static void runner_free(runner *r) {
  for (int i = 0; i < r->n_in; i++) free(r->in[i].data);
  for (int i = 0; i < r->n_out; i++) free(r->out[i].data);
  free(r->context);
  free(r->arena);
  free(r->state);
}

static void print_model(const fv_model *m) {
  printf("model %s (%s): context %zu, arena %zu, state %zu bytes, align %zu\n", m->name, m->precision, m->context_size,
         m->arena_size, m->state_size, m->align);
  for (int k = 0; k < 2; k++) {
    const fv_model_io *ios = k ? m->outputs : m->inputs;
    for (int i = 0; i < (k ? m->num_outputs : m->num_inputs); i++)
      printf("  %s %-16s [%d,%d,%d,%d]%s%s%s\n", k ? "output" : "input ", ios[i].name, ios[i].dims[0], ios[i].dims[1],
             ios[i].dims[2], ios[i].dims[3], ios[i].is_state ? " state" : "", ios[i].binding ? " " : "", ios[i].binding ? ios[i].binding : "");
  }
}

/* ---- profile: Chrome trace events, written as they happen -------------------- */

typedef struct profile {
  int fd;
  int events;
  int64_t t0;
} profile;

static void prof_write(profile *p, const char *s, size_t n) {
  while (n && p->fd >= 0) {
    ssize_t w = write(p->fd, s, n);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) {  /* a full disk must not stop the camera loop: drop the profile */
      fprintf(stderr, "fovea-board: profile write failed (%s); profile dropped\n", strerror(errno));
      close(p->fd);
      p->fd = -1;
      return;
    }
    s += w, n -= (size_t)w;
  }
}

static void prof_event(profile *p, const char *name, int64_t start, int64_t end, long frame) {
  if (p->fd < 0) return;
  char line[192];
  int n = snprintf(line, sizeof line, "%s{\"name\":\"%s\",\"ph\":\"X\",\"pid\":1,\"tid\":1,\"ts\":%.3f,\"dur\":%.3f,\"args\":{\"frame\":%ld}}",
                   p->events++ ? ",\n" : "", name, (double)(start - p->t0) / 1e3, (double)(end - start) / 1e3, frame);
  prof_write(p, line, (size_t)n);
}

static void prof_instant(profile *p, const char *name, int64_t t, long frame) {
  if (p->fd < 0) return;
  char line[160];
  int n = snprintf(line, sizeof line, "%s{\"name\":\"%s\",\"ph\":\"i\",\"s\":\"g\",\"pid\":1,\"tid\":1,\"ts\":%.3f,\"args\":{\"frame\":%ld}}",
                   p->events++ ? ",\n" : "", name, (double)(t - p->t0) / 1e3, frame);
  prof_write(p, line, (size_t)n);
}

static int prof_open(profile *p, const char *path, int64_t t0) {
  p->fd = -1, p->events = 0, p->t0 = t0;
  if (!path) return 0;
  p->fd = open(path, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (p->fd < 0) {
    fprintf(stderr, "fovea-board: %s: cannot create: %s\n", path, strerror(errno));
    return -1;
  }
  static const char head[] = "{\"displayTimeUnit\":\"ms\",\"traceEvents\":[\n";
  prof_write(p, head, sizeof head - 1);
  return 0;
}

static void prof_close(profile *p) {
  if (p->fd < 0) return;
  prof_write(p, "\n]}\n", 4);
  if (p->fd >= 0) close(p->fd);
  p->fd = -1;
}

/* ---- sources -------------------------------------------------------------- */

typedef struct source {
  source_kind kind;
  const options *o;
  fv_v4l2 cap;
  fv_v4l2_config cfg;
  fv_frame_desc file_desc;   /* --raw, and --npy with uint8 RGB frames */
  uint8_t *buf;              /* file frames land here (allocated at start-up) */
  size_t buf_size;
  int npy_float;             /* --npy frames are float32 tensors, loaded straight into input 0 */
  long reopens, dropped;
  int failures;              /* capture failures since the last good frame */
} source;

typedef struct frame {
  const fv_frame_desc *desc; /* NULL: already in the input tensor */
  const uint8_t *data;
  size_t bytes;
  uint32_t sequence;
  int64_t timestamp_ns;      /* 0 if unknown */
} frame;

static void file_path(char *dst, size_t n, const char *pattern, long index) {
  if (strchr(pattern, '%')) snprintf(dst, n, pattern, (int)index);  /* the one %d is the user's */
  else snprintf(dst, n, "%s", pattern);
}

static int write_capture_txt(const char *dir, const fv_frame_desc *d) {
  char path[512], text[256];
  snprintf(path, sizeof path, "%s/capture.txt", dir);
  int n = snprintf(text, sizeof text, "format %s\nwidth %d\nheight %d\nstride %zu\nmatrix %s\nrange %s\n", fv_pixfmt_name(d->format),
                   d->width, d->height, d->stride, d->matrix == FV_MATRIX_BT709 ? "709" : "601",
                   d->range == FV_RANGE_FULL ? "full" : "limited");
  int fd = open(path, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0 || write(fd, text, (size_t)n) != n) {
    fprintf(stderr, "fovea-board: %s: cannot write: %s\n", path, strerror(errno));
    if (fd >= 0) close(fd);
    return -1;
  }
  close(fd);
  return 0;
}

static int read_capture_txt(const char *dir, fv_frame_desc *d) {
  char path[512], text[512], fmt[16] = "", matrix[16] = "601", range[16] = "limited";
  snprintf(path, sizeof path, "%s/capture.txt", dir);
  FILE *f = fopen(path, "r");  /* start-up only */
  if (!f) {
    fprintf(stderr, "fovea-board: %s: cannot open: %s\n", path, strerror(errno));
    return -1;
  }
  size_t n = fread(text, 1, sizeof text - 1, f);
  fclose(f);
  text[n] = '\0';
  memset(d, 0, sizeof *d);
  char *s = strstr(text, "format "), *w = strstr(text, "width "), *h = strstr(text, "height "), *st = strstr(text, "stride ");
  char *mx = strstr(text, "matrix "), *rg = strstr(text, "range ");
  if (!s || !w || !h || !st || sscanf(s, "format %15s", fmt) != 1 || fv_pixfmt_parse(fmt, &d->format) ||
      sscanf(w, "width %d", &d->width) != 1 || sscanf(h, "height %d", &d->height) != 1 || sscanf(st, "stride %zu", &d->stride) != 1 ||
      (mx && sscanf(mx, "matrix %15s", matrix) != 1) || (rg && sscanf(rg, "range %15s", range) != 1)) {
    fprintf(stderr, "fovea-board: %s: malformed (want lines: format, width, height, stride, matrix, range)\n", path);
    return -1;
  }
  d->matrix = !strcmp(matrix, "709") ? FV_MATRIX_BT709 : FV_MATRIX_BT601;
  d->range = !strcmp(range, "full") ? FV_RANGE_FULL : FV_RANGE_LIMITED;
  fv_error err;
  if (fv_frame_check(d, &err) != FV_OK) {
    fprintf(stderr, "fovea-board: %s: %s\n", path, err.msg);
    return -1;
  }
  return 0;
}

/* Opens the source; returns 0 or an exit code. */
static int source_open(source *s, const options *o, const tensor *in0) {
  memset(s, 0, sizeof *s);
  s->o = o;
  fv_v4l2_init(&s->cap);
  const int32_t *d = in0->io->dims;
  fv_error err;
  if (o->v4l2) {
    s->kind = SRC_V4L2;
    s->cfg = (fv_v4l2_config){.format = o->format, .width = o->width ? o->width : d[3], .height = o->height ? o->height : d[2],
                              .buffers = o->buffers, .matrix = o->matrix, .range = o->range};
    if (d[1] != 1 && d[1] != 3) {
      fprintf(stderr, "fovea-board: input '%s' has %d channels; camera frames convert to 1 or 3\n", in0->io->name, d[1]);
      return EXIT_IO;
    }
    if (fv_v4l2_open(&s->cap, o->v4l2, &s->cfg, &err) != FV_OK) {
      fprintf(stderr, "fovea-board: %s\n", err.msg);
      return EXIT_CAPTURE_START;
    }
    const fv_frame_desc *c = &s->cap.desc;
    printf("capture %s: %s (%s), %s %dx%d stride %zu, BT.%s %s range, %u buffers%s%s\n", o->v4l2, s->cap.card, s->cap.driver,
           fv_pixfmt_name(c->format), c->width, c->height, c->stride, c->matrix == FV_MATRIX_BT709 ? "709" : "601",
           c->range == FV_RANGE_FULL ? "full" : "limited", s->cap.n_buffers, s->cap.adjusted[0] ? "; " : "", s->cap.adjusted);
    if (o->dump_raw && write_capture_txt(o->out, c)) return EXIT_IO;
    return 0;
  }
  if (o->raw) {
    s->kind = SRC_RAW;
    if (read_capture_txt(o->raw, &s->file_desc)) return EXIT_IO;
    char path[512];
    fv_npy_info info;
    snprintf(path, sizeof path, "%s/raw_0000.npy", o->raw);
    if (fv_npy_probe(path, &info, &err) != FV_OK) {
      fprintf(stderr, "fovea-board: %s\n", err.msg);
      return EXIT_IO;
    }
    s->buf_size = info.bytes;
  } else {
    s->kind = SRC_NPY;
    char path[512];
    fv_npy_info info;
    file_path(path, sizeof path, o->npy, 0);
    if (fv_npy_probe(path, &info, &err) != FV_OK) {
      fprintf(stderr, "fovea-board: %s\n", err.msg);
      return EXIT_IO;
    }
    if (info.dtype == FV_NPY_F32) {
      /* a float tensor of exactly input 0's shape, [C,H,W] or [1,C,H,W] */
      int ok = info.bytes == in0->count * sizeof(float) && (info.rank == 3 || info.rank == 4);
      for (int k = 0; ok && k < info.rank; k++) ok = info.dims[info.rank - 1 - k] == d[3 - k];
      if (!ok) {
        fprintf(stderr, "fovea-board: %s: float32 frames must have input '%s''s shape [1,%d,%d,%d]\n", path, in0->io->name, d[1], d[2], d[3]);
        return EXIT_IO;
      }
      s->npy_float = 1;
      return 0;
    }
    if (info.rank != 3 || info.dims[2] != 3) {
      fprintf(stderr, "fovea-board: %s: uint8 frames must be H x W x 3 (RGB)\n", path);
      return EXIT_IO;
    }
    s->file_desc = (fv_frame_desc){.format = FV_PIX_RGB24, .width = (int)info.dims[1], .height = (int)info.dims[0],
                                   .stride = (size_t)info.dims[1] * 3, .matrix = o->matrix == FV_MATRIX_BT709 ? FV_MATRIX_BT709 : FV_MATRIX_BT601};
    if (fv_frame_check(&s->file_desc, &err) != FV_OK) {
      fprintf(stderr, "fovea-board: %s: %s\n", path, err.msg);
      return EXIT_IO;
    }
    s->buf_size = info.bytes;
  }
  if (!(s->buf = malloc(s->buf_size ? s->buf_size : 1))) {
    fprintf(stderr, "fovea-board: out of memory for a %zu-byte frame buffer\n", s->buf_size);
    return EXIT_IO;
  }
  return 0;
}

static void source_close(source *s) {
  fv_v4l2_close(&s->cap);
  free(s->buf);
  s->buf = NULL;
}

/* Outcome of getting one frame. */
typedef enum { GOT_FRAME, GOT_END, GOT_STOP, GOT_ERROR } got;

/* Closes and reopens the camera after a timeout, disconnect or stream error.
 * s->failures counts failures since the last good frame, across reopens, so a
 * camera that reopens but never delivers still runs out of --retries.
 * Returns 0 when streaming again. */
static int reopen(source *s, const char *why, profile *prof, long index, const fv_model *m, void *context) {
  const options *o = s->o;
  const fv_frame_desc before = s->cap.desc;
  while (!stop_requested) {
    if (s->failures >= o->retries) {
      fprintf(stderr, "fovea-board: %s: giving up after %s: %d reopen%s without a frame\n", o->v4l2, why, s->failures,
              s->failures == 1 ? "" : "s");
      return -1;
    }
    int attempt = ++s->failures;
    fv_v4l2_close(&s->cap);
    /* back off: a disconnected device needs a moment to come back */
    struct timespec ts = {.tv_sec = 0, .tv_nsec = 200000000L * (attempt < 4 ? attempt : 4)};
    nanosleep(&ts, NULL);
    fv_error err;
    if (fv_v4l2_open(&s->cap, o->v4l2, &s->cfg, &err) != FV_OK) {
      fprintf(stderr, "fovea-board: reopen %d/%d after %s failed: %s\n", attempt, o->retries, why, err.msg);
      continue;
    }
    const fv_frame_desc *c = &s->cap.desc;
    if (o->dump_raw && (c->width != before.width || c->height != before.height || c->stride != before.stride)) {
      fprintf(stderr, "fovea-board: %s came back as %dx%d stride %zu, not %dx%d stride %zu: the raw dump would not replay\n",
              o->v4l2, c->width, c->height, c->stride, before.width, before.height, before.stride);
      return -1;
    }
    s->reopens++;
    /* frames are missing: the recurrent state no longer follows the scene */
    if (m->reset) m->reset(context);
    printf("reopened %s after %s (attempt %d/%d): %s %dx%d; recurrent state reset\n", o->v4l2, why, attempt, o->retries,
           fv_pixfmt_name(c->format), c->width, c->height);
    prof_instant(prof, "reopen", now_ns(), index);
    return 0;
  }
  return -1;
}

static got next_camera(source *s, frame *f, profile *prof, long index, const fv_model *m, void *context) {
  int bad_in_a_row = 0;
  for (;;) {
    if (stop_requested) return GOT_STOP;
    fv_v4l2_frame vf;
    fv_error err;
    if (fv_v4l2_next(&s->cap, s->o->timeout_ms, &vf, &err) == FV_OK) {
      s->failures = 0;
      *f = (frame){.desc = &s->cap.desc, .data = vf.data, .bytes = vf.bytes, .sequence = vf.sequence, .timestamp_ns = vf.timestamp_ns};
      return GOT_FRAME;
    }
    fv_v4l2_fault kind = s->cap.fault;
    if (kind == FV_V4L2_INTR) return GOT_STOP;
    if (kind == FV_V4L2_BADFRAME && ++bad_in_a_row <= MAX_BAD_IN_A_ROW) {
      s->dropped++;
      fprintf(stderr, "fovea-board: %s (dropped)\n", err.msg);
      prof_instant(prof, "dropped", now_ns(), index);
      continue;
    }
    fprintf(stderr, "fovea-board: %s\n", err.msg);
    if (reopen(s, fv_v4l2_fault_name(kind), prof, index, m, context)) return stop_requested ? GOT_STOP : GOT_ERROR;
    bad_in_a_row = 0;
  }
}

static got next_file(source *s, frame *f, long index, float *in0, size_t in0_count) {
  char path[512];
  fv_npy_info info;
  fv_error err;
  if (s->kind == SRC_RAW) snprintf(path, sizeof path, "%s/raw_%04ld.npy", s->o->raw, index);
  else file_path(path, sizeof path, s->o->npy, index);
  if (index > 0 && access(path, F_OK) != 0 && (s->kind == SRC_RAW || strchr(s->o->npy, '%'))) return GOT_END;
  void *dst = s->npy_float ? (void *)in0 : s->buf;
  size_t cap = s->npy_float ? in0_count * sizeof(float) : s->buf_size;
  if (fv_npy_load(path, dst, cap, &info, &err) != FV_OK) {
    fprintf(stderr, "fovea-board: %s\n", err.msg);
    return GOT_ERROR;
  }
  if (s->npy_float && info.dtype != FV_NPY_F32) {
    fprintf(stderr, "fovea-board: %s: float32 expected, like frame 0\n", path);
    return GOT_ERROR;
  }
  if (s->npy_float && info.bytes != cap) {
    fprintf(stderr, "fovea-board: %s: %zu bytes; the input tensor takes %zu\n", path, info.bytes, cap);
    return GOT_ERROR;
  }
  *f = (frame){.desc = s->npy_float ? NULL : &s->file_desc, .data = s->buf, .bytes = info.bytes, .sequence = (uint32_t)index};
  return GOT_FRAME;
}

/* ---- outputs -------------------------------------------------------------- */

static void safe_name(char *dst, size_t n, const char *name) {
  size_t i = 0;
  for (; name[i] && i + 1 < n; i++) {
    char c = name[i];
    dst[i] = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' || c == '-' || c == '.' ? c : '_';
  }
  dst[i] = '\0';
}

static int write_outputs(const options *o, const runner *r, long index) {
  for (int j = 0; j < r->n_out; j++) {
    char path[512], name[64];
    int64_t dims[4];
    for (int d = 0; d < 4; d++) dims[d] = r->out[j].io->dims[d];
    safe_name(name, sizeof name, r->out[j].io->name);
    snprintf(path, sizeof path, "%s/out_%04ld_%s.npy", o->out, index, name);
    fv_error err;
    if (fv_npy_save(path, FV_NPY_F32, dims, 4, r->out[j].data, &err) != FV_OK) {
      fprintf(stderr, "fovea-board: %s\n", err.msg);
      return -1;
    }
  }
  return 0;
}

/* The inputs exactly as the model read them, as a directory of <name>.npy:
 * `fovea run --frames 'DIR/in_*'` feeds them to the host references. */
static int dump_inputs(const options *o, const runner *r, long index) {
  char dir[512];
  snprintf(dir, sizeof dir, "%s/in_%04ld", o->out, index);
  if (mkdir(dir, 0777) && errno != EEXIST) {
    fprintf(stderr, "fovea-board: %s: cannot create: %s\n", dir, strerror(errno));
    return -1;
  }
  for (int j = 0; j < r->n_in; j++) {
    char path[640], name[64];
    int64_t dims[4];
    for (int d = 0; d < 4; d++) dims[d] = r->in[j].io->dims[d];
    safe_name(name, sizeof name, r->in[j].io->name);
    snprintf(path, sizeof path, "%s/%s.npy", dir, name);
    fv_error err;
    if (fv_npy_save(path, FV_NPY_F32, dims, 4, r->in[j].data, &err) != FV_OK) {
      fprintf(stderr, "fovea-board: %s\n", err.msg);
      return -1;
    }
  }
  return 0;
}

static int dump_raw(const options *o, const frame *f, long index) {
  char path[512];
  int64_t dims[1] = {(int64_t)f->bytes};
  fv_error err;
  snprintf(path, sizeof path, "%s/raw_%04ld.npy", o->out, index);
  if (fv_npy_save(path, FV_NPY_U8, dims, 1, f->data, &err) != FV_OK) {
    fprintf(stderr, "fovea-board: %s\n", err.msg);
    return -1;
  }
  return 0;
}

/* ---- main ----------------------------------------------------------------- */

typedef struct stats {
  long frames;
  double infer_min, infer_max, infer_sum, lat_max;
} stats;

static int run_frames(const options *o, runner *r, source *s, fv_marker *mk, profile *prof, stats *st) {
  const fv_model *m = r->m;
  const float *ins[MAX_IO];
  float *outs[MAX_IO];
  for (int i = 0; i < r->n_in; i++) ins[i] = r->in[i].data;
  for (int j = 0; j < r->n_out; j++) outs[j] = r->out[j].data;
  const int32_t *d = r->in[0].io->dims;
  memset(st, 0, sizeof *st);
  for (long i = 0; !o->frames || i < o->frames; i++) {
    frame f;
    int64_t t0 = now_ns();
    got g = s->kind == SRC_V4L2 ? next_camera(s, &f, prof, i, m, r->context) : next_file(s, &f, i, r->in[0].data, r->in[0].count);
    if (g == GOT_END) return 0;
    if (g == GOT_STOP) return EXIT_INTERRUPTED;
    if (g == GOT_ERROR) return s->kind == SRC_V4L2 ? EXIT_CAPTURE_LOST : EXIT_IO;
    int64_t t1 = now_ns();
    if (f.desc) {
      fv_error err;
      if (fv_frame_to_nchw(f.desc, f.data, f.bytes, r->in[0].data, d[1], d[2], d[3], &err) != FV_OK) {
        fprintf(stderr, "fovea-board: frame %ld: %s\n", i, err.msg);
        return EXIT_IO;
      }
    }
    if (o->dump_raw && dump_raw(o, &f, i)) return EXIT_IO;
    if (s->kind == SRC_V4L2) {
      fv_error err;  /* hand the buffer back before inference: the driver can fill it meanwhile */
      if (fv_v4l2_release(&s->cap, &err) != FV_OK) fprintf(stderr, "fovea-board: %s\n", err.msg);
    }
    int64_t t2 = now_ns();
    fv_error err;
    if (fv_marker_set(mk, 1, &err) != FV_OK) fprintf(stderr, "fovea-board: %s\n", err.msg);
    int rc = m->run(r->context, ins, outs);
    if (fv_marker_set(mk, 0, &err) != FV_OK) fprintf(stderr, "fovea-board: %s\n", err.msg);
    int64_t t3 = now_ns();
    if (rc) {
      fprintf(stderr, "fovea-board: frame %ld: model '%s' run failed (%d)\n", i, m->name, rc);
      return EXIT_IO;
    }
    if (o->out && write_outputs(o, r, i)) return EXIT_IO;
    if (o->dump_input && dump_inputs(o, r, i)) return EXIT_IO;
    int64_t t4 = now_ns();
    /* latency from the driver's capture timestamp when it is on our clock */
    int64_t lat = f.timestamp_ns > 0 && f.timestamp_ns <= t3 && t3 - f.timestamp_ns < 10000000000LL ? t3 - f.timestamp_ns : t3 - t0;
    prof_event(prof, "acquire", t0, t1, i);
    prof_event(prof, "convert", t1, t2, i);
    prof_event(prof, "infer", t2, t3, i);
    if (o->out) prof_event(prof, "write", t3, t4, i);
    printf("frame %ld seq %u: wait %.2f ms, convert %.2f ms, infer %.2f ms, write %.2f ms, latency %.2f ms\n", i, f.sequence, ms(t1 - t0),
           ms(t2 - t1), ms(t3 - t2), ms(t4 - t3), ms(lat));
    double inf = ms(t3 - t2);
    st->infer_min = st->frames == 0 || inf < st->infer_min ? inf : st->infer_min;
    st->infer_max = inf > st->infer_max ? inf : st->infer_max;
    st->infer_sum += inf;
    st->lat_max = ms(lat) > st->lat_max ? ms(lat) : st->lat_max;
    st->frames++;
  }
  return 0;
}

int main(int argc, char **argv) {
  setvbuf(stdout, stdout_buf, _IOLBF, sizeof stdout_buf);
  options o;
  if (parse_args(argc, argv, &o)) return EXIT_USAGE;
  if (o.npy && !strchr(o.npy, '%') && !o.frames) o.frames = 1;  /* one still image: one frame unless told */
  const fv_model *m = &fv_compiled_model;
  if (o.model && strcmp(o.model, m->name)) {
    fprintf(stderr, "fovea-board: this binary is built with model '%s', not '%s'\n", m->name, o.model);
    return EXIT_USAGE;
  }
  if (o.info) {
    print_model(m);
    return 0;
  }
  struct sigaction sa;
  memset(&sa, 0, sizeof sa);
  sa.sa_handler = on_signal;  /* no SA_RESTART: poll() returns EINTR and the loop stops */
  sigaction(SIGINT, &sa, NULL);
  sigaction(SIGTERM, &sa, NULL);

  int64_t t_start = now_ns();
  runner r;
  source s;
  fv_marker mk;
  profile prof = {.fd = -1};
  fv_marker_none(&mk);
  memset(&s, 0, sizeof s);
  fv_v4l2_init(&s.cap);
  int code = 0;
  if (runner_setup(&r, m)) code = EXIT_IO;
  if (!code && o.out && mkdir(o.out, 0755) && errno != EEXIST) {
    fprintf(stderr, "fovea-board: %s: cannot create: %s\n", o.out, strerror(errno));
    code = EXIT_IO;
  }
  if (!code) {
    fv_error err;  /* the marker first: a busy line is a start-up error before the camera streams */
    if (o.gpio && fv_marker_open(&mk, o.gpio, "fovea-board", &err) != FV_OK) {
      fprintf(stderr, "fovea-board: %s\n", err.msg);
      code = EXIT_GPIO;
    } else if (o.gpio) {
      printf("marker %s\n", mk.what);
    }
  }
  if (!code) code = source_open(&s, &o, &r.in[0]);
  if (!code && prof_open(&prof, o.profile, t_start)) code = EXIT_IO;
  stats st = {0};
  size_t heap0 = heap_in_use(), heap1 = heap0;
  if (!code) {
    printf("running %s (%s) on %s\n", m->name, m->precision, o.v4l2 ? o.v4l2 : o.npy ? o.npy : o.raw);
    code = run_frames(&o, &r, &s, &mk, &prof, &st);
    heap1 = heap_in_use();
  }
  fv_marker_close(&mk);  /* low and released, whatever happened */
  if (st.frames)
    printf("done: %ld frames, %ld dropped, %ld reopens; infer min %.2f mean %.2f max %.2f ms, latency max %.2f ms; heap growth in the loop %ld bytes\n",
           st.frames, s.dropped, s.reopens, st.infer_min, st.infer_sum / (double)st.frames, st.infer_max, st.lat_max,
           (long)heap1 - (long)heap0);
  else if (!code)
    printf("done: 0 frames\n");
  if (code == EXIT_INTERRUPTED) fprintf(stderr, "fovea-board: stopped by signal after %ld frames\n", st.frames);
  prof_close(&prof);
  source_close(&s);
  runner_free(&r);
  return code;
}
