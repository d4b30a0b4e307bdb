/* fovea run: a model on .npy tensors or on an EXR frame sequence. */
#include <errno.h>
#include <glob.h>
#include <libgen.h>
#ifdef __GLIBC__
#include <malloc.h>
#endif
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "commands.h"
#include "frames.h"
#include "io/atomic_file.h"
#include "io/npy.h"
#include "foveate.h"
#include "model.h"

#define MAX_INPUTS 32

static const char *run_usage =
    "usage: fovea run MODEL.onnx --precision P [--qparams Q.fvq] --input NAME=FILE.npy ... --out DIR\n"
    "       fovea run MODEL.onnx --precision P [--qparams Q.fvq] --frames 'GLOB' --out DIR\n"
    "  --precision P   fp32 (the float reference), fp32-fast (fp32 by the optimized fused multiply-add\n"
    "                  convolutions, within 1e-5 of the reference), fp32-acc64 (convolutions accumulate in double),\n"
    "                  fp16 (binary16 storage, fp32 accumulation), fp16-acc16 (binary16\n"
    "                  accumulation too), int8 (the integer reference\n"
    "                  the generated code reproduces bit for bit), mixed (per layer, from Q)\n"
    "  --qparams Q     quantization parameters from fovea calibrate (int8, mixed)\n"
    "  --input N=F     bind graph input N to a float32 .npy file; writes DIR/<output>.npy for every output;\n"
    "                  recurrent state inputs not given start at zero; an integer input (a shape,\n"
    "                  axes, pads, indices) becomes a constant of the values given\n"
    "  --frames GLOB   run EXR frames in sorted order, carrying recurrent state (reset at each new\n"
    "                  directory); inputs bound to EXR layers by the model's metadata. If GLOB matches\n"
    "                  directories, each is a frame of <input>.npy files (the generated runner's\n"
    "                  format) and DIR/<frame>/<output>.npy is written; else DIR/<frame name>.exr\n"
    "                  with the bound outputs\n"
    "  --out DIR       output directory (created if missing)\n"
    "  --dump-inputs D with EXR frames: also write each frame's bound inputs as D/<frame>/<input>.npy,\n"
    "                  the frame format of a generated model_run\n"
    "  --gaze X,Y      a foveated frame (docs/foveation.md): the network on a window around the gaze,\n"
    "                  the same network on the frame at 1/S elsewhere; with --input or .npy frames.\n"
    "                  Prints 'foveal region x0,y0,x1,y1' (the window, clipped to the frame)\n"
    "  --gaze-file F   the gaze per frame, one 'X,Y' a line (the last repeats)\n"
    "  --fovea-radius PX  foveal disc (default 128): bit-identical with the full frame inside\n"
    "  --fovea-blend PX   linear ramp to the periphery outside the disc (default 16)\n"
    "  --periphery-scale S  periphery at 1/S of the frame, a power of two (default 4)\n"
    "  --time          with --input or .npy frames: print the interpreter's ms/frame\n"
    "  --state-margin PX  recurrent state not written back this near the window's inner sides (default 0)\n"
    "  --state-refresh N|keep  recurrent state outside the window that no window wrote for more than N frames\n"
    "                  is replaced by the first ring's (the same network at 1/S), upsampled; keep: left stale\n"
    "                  (default 2 when the first ring is the same network, else keep)\n"
    "  --foveated CONFIG  the rings by eccentricity (docs/foveation.md); --fovea-radius, --fovea-blend\n"
    "                  and --state-refresh given too override it\n";

/* Foveation settings and state across the frames of one fovea run. */
static struct {
  int on, fixed_x, fixed_y, frame;
  int radius, blend, refresh, blend_given, refresh_given;  /* given on the command line: override the config */
  const char *config;
  FILE *file;
  fv_fovea_opts o;
  fv_foveated f;
  int ready;
} gaze = {.o = FV_FOVEA_DEFAULTS};

static int fail(const char *msg) {
  fprintf(stderr, "fovea run: %s\n", msg);
  return 1;
}

/* --out and its missing parents (mkdir -p); the files in it are written atomically. */
static int make_dir(const char *dir) {
  fv_error err = {0};
  return fv_make_dirs(dir, &err) ? fail(err.msg) : 0;
}

static double now_ms(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

static void sanitize_name(const char *name, char *out, size_t size) {
  snprintf(out, size, "%s", name);
  for (char *p = out; *p; p++)
    if (*p == '/' || *p == '\\') *p = '_';
}

/* The gaze of the next frame: fixed, or the next line of --gaze-file (the last repeats). */
static int next_gaze(int *x, int *y) {
  char line[256];
  if (gaze.file && fgets(line, sizeof line, gaze.file)) {
    if (sscanf(line, "%d,%d", &gaze.fixed_x, &gaze.fixed_y) != 2 && sscanf(line, "%d %d", &gaze.fixed_x, &gaze.fixed_y) != 2) {
      fprintf(stderr, "fovea run: --gaze-file: line %d: expected X,Y\n", gaze.frame + 1);
      return 1;
    }
  }
  *x = gaze.fixed_x, *y = gaze.fixed_y;
  gaze.frame++;
  return 0;
}

/* One foveated frame of full-frame arrays (foveate.h); outputs as run_tensors writes them. */
static int run_gaze(fv_host_model *m, const fv_run_precision *prec, int n, const char **names, fv_array *arrays,
                    const char *out_dir) {
  fv_error err = {0};
  if (!gaze.ready) {
    int w = 0, h = 0;  /* the frame: the largest image given */
    for (int i = 0; i < n; i++)
      if (arrays[i].rank == 4 && arrays[i].dims[2] * arrays[i].dims[3] > (int64_t)w * h)
        w = (int)arrays[i].dims[3], h = (int)arrays[i].dims[2];
    if (!w) return fail("--gaze needs image inputs (N x C x H x W)");
    if (fv_foveated_init(&gaze.f, m->graph.path, prec, w, h, &gaze.o, &err)) return fail(err.msg);
    gaze.ready = 1;
  }
  fv_foveated *f = &gaze.f;
  const float *in[MAX_INPUTS] = {0};
  if (f->g.num_inputs > MAX_INPUTS) return fail("too many inputs");
  for (int k = 0; k < f->g.num_inputs; k++) {
    const fv_tensor *t = &f->g.tensors[f->g.inputs[k]];
    int64_t want = fv_tensor_count(t);
    if (fv_foveated_input_frame_sized(f, k)) want = want / (f->pad_w * f->pad_h) * f->frame_w * f->frame_h;
    for (int i = 0; i < n; i++)
      if (!strcmp(names[i], t->name)) {
        if ((int64_t)fv_array_count(&arrays[i]) != want) {
          fprintf(stderr, "fovea run: input \"%s\": %zu values, the foveated model needs %lld\n", names[i],
                  fv_array_count(&arrays[i]), (long long)want);
          return 1;
        }
        in[k] = arrays[i].data;
      }
    if (!in[k] && !fv_host_model_is_state_input(m, fv_graph_find_tensor(&m->graph, t->name))) {
      fprintf(stderr, "fovea run: %s: input \"%s\" not given (use --input %s=FILE.npy)\n", m->graph.path, t->name,
              t->name);
      return 1;
    }
  }
  float *out[MAX_INPUTS] = {0};
  int64_t dims[MAX_INPUTS][4];
  int rc = 1, gx, gy;
  if (f->g.num_outputs > MAX_INPUTS) return fail("too many outputs");
  for (int k = 0; k < f->g.num_outputs; k++)
    if (!(out[k] = malloc(((size_t)fv_foveated_output_count(f, k, dims[k]) + 1) * sizeof(float)))) {
      fail("out of memory");
      goto done;
    }
  if (next_gaze(&gx, &gy)) goto done;
  if (fv_foveated_frame(f, gx, gy, in, out, &err)) {
    fail(err.msg);
    goto done;
  }
  printf("foveal region %d,%d,%d,%d\n", f->win.x0, f->win.y0, f->win.x0 + f->win.w < f->frame_w ? f->win.x0 + f->win.w : f->frame_w,
         f->win.y0 + f->win.h < f->frame_h ? f->win.y0 + f->win.h : f->frame_h);
  if (make_dir(out_dir)) goto done;
  for (int k = 0; k < f->g.num_outputs; k++) {
    fv_array a = {.data = out[k], .rank = 4};
    memcpy(a.dims, dims[k], sizeof a.dims[0] * 4);
    char file[4096], base[256];
    sanitize_name(f->g.tensors[f->g.outputs[k]].name, base, sizeof base);
    snprintf(file, sizeof file, "%s/%s.npy", out_dir, base);
    if (fv_npy_write(file, &a, &err)) {
      fail(err.msg);
      goto done;
    }
  }
  rc = 0;
done:
  for (int k = 0; k < f->g.num_outputs; k++) free(out[k]);
  return rc;
}

/* --input specs read as full-frame arrays for run_gaze (fv_host_model_bind_inputs
 * binds into a model prepared at the frame's size, which the foveated path never runs). */
static int run_gaze_specs(fv_host_model *m, const fv_run_precision *prec, int n, char **specs, const char *out_dir) {
  fv_array arrays[MAX_INPUTS] = {0};
  const char *names[MAX_INPUTS];
  char name_buf[MAX_INPUTS][256];
  fv_error err = {0};
  int rc = 1, read = 0;
  if (n > MAX_INPUTS) return fail("too many --input options");
  for (; read < n; read++) {
    const char *eq = strchr(specs[read], '=');
    if (!eq || eq == specs[read] || (size_t)(eq - specs[read]) >= sizeof name_buf[read]) {
      fprintf(stderr, "fovea run: --input %s: expected NAME=FILE.npy\n", specs[read]);
      goto done;
    }
    snprintf(name_buf[read], sizeof name_buf[read], "%.*s", (int)(eq - specs[read]), specs[read]);
    names[read] = name_buf[read];
    const int t = fv_graph_find_tensor(&m->graph, names[read]);
    if (t >= 0 && m->graph.tensors[t].dtype == FV_DTYPE_INT64) {
      fprintf(stderr, "fovea run: --input %s: integer inputs are not supported with --gaze\n", specs[read]);
      goto done;
    }
    if (fv_npy_read(eq + 1, &arrays[read], &err)) {
      fail(err.msg);
      goto done;
    }
  }
  rc = run_gaze(m, prec, n, names, arrays, out_dir);
done:
  for (int k = 0; k < read; k++) fv_array_free(&arrays[k]);
  return rc;
}

static double tensor_ms;  /* the interpreter's time over the --input and .npy frames run */
static int tensor_frames, show_time;

static int run_tensors(fv_host_model *m, const fv_run_precision *prec, int n, char **specs, const char *out_dir) {
  fv_error err = {0};
  int rc = 1;
  if (gaze.on) return run_gaze_specs(m, prec, n, specs, out_dir);
  if (fv_host_model_bind_inputs(m, n, specs, prec, NULL, &err)) {
    fail(err.msg);
    goto done;
  }
  double t0 = now_ms();
  if (fv_interp_run(&m->interp, &err)) {
    fail(err.msg);
    goto done;
  }
  tensor_ms += now_ms() - t0, tensor_frames++;
  if (make_dir(out_dir)) goto done;
  for (int k = 0; k < m->graph.num_outputs; k++) {
    const fv_tensor *t = &m->graph.tensors[m->graph.outputs[k]];
    fv_array a;
    if (fv_host_model_read(m, m->graph.outputs[k], &a, &err)) {  /* cropped to the frame */
      fail(err.msg);
      goto done;
    }
    char file[4096], base[256];
    sanitize_name(t->name, base, sizeof base);
    snprintf(file, sizeof file, "%s/%s.npy", out_dir, base);
    fv_status st = fv_npy_write(file, &a, &err);
    fv_array_free(&a);
    if (st) {
      fail(err.msg);
      goto done;
    }
  }
  fv_host_model_carry_state(m);
  rc = 0;
done:
  return rc;
}

typedef struct frame_run {
  fv_host_model *m;
  const fv_run_precision *prec;
  const char *out_dir, *dump_dir;
  double total_ms;
  size_t total;
  fv_progress progress;
} frame_run;

/* The bound inputs of a frame as DIR/<frame>/<input>.npy: the frame format of
 * generated runners, so they can be fed the same frames. */
static fv_status dump_inputs(fv_host_model *m, const char *dir, const char *frame, fv_error *err) {
  char copy[4096], sub[4096 + 256];
  snprintf(copy, sizeof copy, "%s", frame);
  char *dot = strrchr(copy, '.');
  if (dot) *dot = 0;
  snprintf(sub, sizeof sub, "%s/%s", dir, basename(copy));
  fv_status st = fv_make_dirs(sub, err);  /* and dir above it */
  if (st) return st;
  for (int i = 0; i < m->graph.num_inputs; i++) {
    int t = m->graph.inputs[i];
    if (fv_host_model_is_state_input(m, t)) continue;
    const fv_tensor *ts = &m->graph.tensors[t];
    fv_array a;  /* at the frame's size, as the generated model takes it */
    st = fv_host_model_read(m, t, &a, err);
    if (st) return st;
    char path[8600];
    snprintf(path, sizeof path, "%s/%s.npy", sub, ts->name);
    st = fv_npy_write(path, &a, err);
    fv_array_free(&a);
    if (st) return st;
  }
  return FV_OK;
}

static fv_status run_one_frame(void *user, const char *path, size_t index, int new_sequence,
                               const fv_exr_image *img, fv_error *err) {
  frame_run *r = user;
  fv_status st = FV_OK;
  if (index == 0) fv_progress_begin(&r->progress, "run", r->total);
  if (!r->m->prepared) {
    fv_bind bind = {.height = img->height, .width = img->width};
    st = fv_host_model_prepare_frame(r->m, &bind, r->prec, path, err);
  }
  if (!st && new_sequence) fv_host_model_reset_state(r->m);
  if (!st) st = fv_host_model_bind_frame(r->m, path, img, err);
  if (!st && r->dump_dir) st = dump_inputs(r->m, r->dump_dir, path, err);
  double t0 = now_ms();
  if (!st) st = fv_interp_run(&r->m->interp, err);
  r->total_ms += now_ms() - t0;
  char copy[4096], file[4096 + 256];
  snprintf(copy, sizeof copy, "%s", path);
  snprintf(file, sizeof file, "%s/%s", r->out_dir, basename(copy));
  if (!st) st = fv_host_model_write_frame(r->m, file, img, err);
  if (st) {
    fv_progress_clear(&r->progress);
    return st;
  }
  fv_host_model_carry_state(r->m);
  fv_progress_update(&r->progress, index + 1);
  return FV_OK;
}

/* Frames as directories of <input>.npy: the format of the generated runner. */
static int run_npy_frames(fv_host_model *m, const fv_run_precision *prec, const glob_t *gl, const char *out_dir) {
  if (make_dir(out_dir)) return 1;
  fv_progress progress;
  fv_progress_begin(&progress, "run", gl->gl_pathc);
  for (size_t f = 0; f < gl->gl_pathc; f++) {
    char *specs[MAX_INPUTS], bufs[MAX_INPUTS][4600], dir[4096 + 256], copy[4096];
    int n = 0;
    for (int i = 0; i < m->graph.num_inputs && n < MAX_INPUTS; i++) {
      int t = m->graph.inputs[i];
      if (fv_host_model_is_state_input(m, t)) continue;
      snprintf(bufs[n], sizeof bufs[n], "%s=%s/%s.npy", m->graph.tensors[t].name, gl->gl_pathv[f], m->graph.tensors[t].name);
      specs[n] = bufs[n];
      n++;
    }
    snprintf(copy, sizeof copy, "%s", gl->gl_pathv[f]);
    snprintf(dir, sizeof dir, "%s/%s", out_dir, basename(copy));
    fv_progress_clear(&progress);  /* run_tensors prints its errors itself */
    if (run_tensors(m, prec, n, specs, dir)) return 1;
    fv_progress_update(&progress, f + 1);
  }
  return 0;
}

static int run_frames(fv_host_model *m, const fv_run_precision *prec, const char *precision, const char *pattern,
                      const char *out_dir, const char *dump_dir) {
  fv_error err = {0};
  if (fv_frames_check_unique_names(pattern, &err)) return fail(err.msg);
  glob_t gl;
  if (glob(pattern, GLOB_ONLYDIR, NULL, &gl) == 0 && gl.gl_pathc) {
    struct stat sb;
    if (stat(gl.gl_pathv[0], &sb) == 0 && S_ISDIR(sb.st_mode)) {
      int rc = run_npy_frames(m, prec, &gl, out_dir);
      globfree(&gl);
      return rc;
    }
  }
  globfree(&gl);
  if (gaze.on) return fail("--gaze takes --input or .npy frame directories (EXR frames: not yet)");
  if (make_dir(out_dir)) return 1;
  frame_run r = {.m = m, .prec = prec, .out_dir = out_dir, .dump_dir = dump_dir};
  if (fv_for_each_frame(pattern, run_one_frame, &r, &r.total, &err)) {
    fv_progress_clear(&r.progress);  /* a frame that did not read never reached run_one_frame */
    return fail(err.msg);
  }
  printf("%zu frames, %.1f ms/frame (%s reference)\n", r.total, r.total_ms / (double)r.total, precision);
  return 0;
}

/* The foveated run's time: the window, each ring, the rest. */
static void print_gaze_time(const fv_foveated *f) {
  const double n = f->frames;
  if (f->num_rings == 1 && f->rings[0].spec.kind == FV_RING_NETWORK) {  /* the line bench/foveation_time.py reads */
    printf("foveated: %.2f ms/frame (fovea window %dx%d %.2f ms, periphery 1/%d %.2f ms, gather and composite %.2f ms)\n",
           (f->fov_ms + f->per_ms + f->rest_ms) / n, f->win_w, f->win_h, f->fov_ms / n, f->rings[0].spec.scale,
           f->per_ms / n, f->rest_ms / n);
    return;
  }
  printf("foveated: %.2f ms/frame (fovea window %dx%d %.2f ms", (f->fov_ms + f->per_ms + f->rest_ms) / n, f->win_w,
         f->win_h, f->fov_ms / n);
  for (int j = 0; j < f->num_rings; j++) {
    const fv_ring_spec *r = &f->rings[j].spec;
    if (r->kind == FV_RING_ATROUS) printf(", ring %d atrous %.2f ms", j + 1, f->rings[j].ms / n);
    else printf(", ring %d network 1/%d %.2f ms", j + 1, r->scale, f->rings[j].ms / n);
  }
  printf(", gather and composite %.2f ms)\n", f->rest_ms / n);
}

/* What the run had to bend, for every kind of input (EXR frames, .npy frame
 * directories, --input), counted over all frames run. */
static void report_numerics(const fv_host_model *m) {
  if (!m->prepared) return;
  if (m->interp.f16_saturated)
    printf("warning: %zu values saturated at the fp16 limit of 65504\n", m->interp.f16_saturated);
  if (m->interp.inputs_sanitized)
    printf("warning: %zu input values were clamped to +-%g (Inf or out of domain; docs/numerics.md)\n",
           m->interp.inputs_sanitized, (double)FV_INPUT_LIMIT);
}

/* The foveation options: the config's, then what the command line overrides. */
static int gaze_options(void) {
  if (gaze.config) {
    fv_fovea_config c;
    fv_error err = {0};
    if (fv_fovea_config_read(gaze.config, &c, &err)) return fail(err.msg);
    c.o.periph_scale = gaze.o.periph_scale, c.o.state_margin = gaze.o.state_margin;
    gaze.o = c.o;
    if (!gaze.on) return fail("--foveated needs --gaze X,Y or --gaze-file F");
  }
  if (gaze.radius) gaze.o.radius = gaze.radius;
  if (gaze.blend_given) gaze.o.blend = gaze.blend;
  if (gaze.refresh_given) gaze.o.state_refresh = gaze.refresh;
  return 0;
}

int fv_cmd_run(int argc, char **argv) {
#ifdef __GLIBC__
  /* Frames allocate and free the same large arrays (.npy inputs, outputs): keep the
   * freed memory in the process, so later frames reuse it instead of faulting in
   * fresh pages from the kernel (most of a frame's system time otherwise). */
  mallopt(M_MMAP_MAX, 0);
  mallopt(M_TRIM_THRESHOLD, -1);
#endif
  const char *model = NULL, *out = NULL, *frames = NULL, *precision = "fp32", *qparams = NULL, *dump = NULL;
  char *inputs[MAX_INPUTS];
  int num_inputs = 0;
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i];
    int has_value = i + 1 < argc;
    if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
      fputs(run_usage, stdout);
      return 0;
    } else if (!strcmp(a, "--precision") && has_value) precision = argv[++i];
    else if (!strcmp(a, "--out") && has_value) out = argv[++i];
    else if (!strcmp(a, "--qparams") && has_value) qparams = argv[++i];
    else if (!strcmp(a, "--dump-inputs") && has_value) dump = argv[++i];
    else if (!strcmp(a, "--frames") && has_value) frames = argv[++i];
    else if (!strcmp(a, "--gaze") && has_value) {
      if (sscanf(argv[++i], "%d,%d", &gaze.fixed_x, &gaze.fixed_y) != 2) return fail("--gaze: expected X,Y in pixels");
      gaze.on = 1;
    } else if (!strcmp(a, "--gaze-file") && has_value) {
      if (!(gaze.file = fopen(argv[++i], "r"))) {
        fprintf(stderr, "fovea run: %s: cannot open: %s\n", argv[i], strerror(errno));
        return 1;
      }
      gaze.on = 1;
    } else if (!strcmp(a, "--time")) show_time = 1;
    else if ((!strcmp(a, "--fovea-radius") || !strcmp(a, "--fovea-blend") || !strcmp(a, "--periphery-scale") ||
              !strcmp(a, "--state-margin")) && has_value) {
      int *dst = !strcmp(a, "--fovea-radius") ? &gaze.radius : !strcmp(a, "--fovea-blend") ? &gaze.blend
                 : !strcmp(a, "--periphery-scale") ? &gaze.o.periph_scale : &gaze.o.state_margin;
      gaze.blend_given |= dst == &gaze.blend;
      if (fv_int_flag("run", a, argv[++i], !strcmp(a, "--fovea-blend") || !strcmp(a, "--state-margin") ? 0 : 1, 1 << 16,
                      "pixels", dst))
        return 2;
    } else if (!strcmp(a, "--state-refresh") && has_value) {
      gaze.refresh_given = 1;
      if (!strcmp(argv[++i], "keep")) gaze.refresh = FV_STATE_KEEP;
      else if (fv_int_flag("run", a, argv[i], 0, 1 << 20, "frames or 'keep'", &gaze.refresh)) return 2;
    } else if (!strcmp(a, "--foveated") && has_value) gaze.config = argv[++i];
    else if (!strcmp(a, "--input") && has_value) {
      if (num_inputs == MAX_INPUTS) return fail("too many --input options");
      inputs[num_inputs++] = argv[++i];
    } else if (a[0] != '-' && !model) model = a;
    else {
      fprintf(stderr, "fovea run: unexpected argument '%s'\n%s", a, run_usage);
      return 2;
    }
  }
  if (!model || !out || (frames && num_inputs)) {  /* no --input: a model with no inputs, or an error naming one */
    fputs(run_usage, stderr);
    return 2;
  }
  if (gaze_options()) return 2;
  fv_run_precision prec;
  if (fv_parse_precision(precision, &prec)) {
    fprintf(stderr, "fovea run: --precision %s is not supported (fp32, fp32-fast, fp32-acc64, fp16, fp16-acc16, int8, mixed)\n", precision);
    return 2;
  }
  prec.qparams = qparams;
  fv_host_model m;
  fv_error err = {0};
  if (fv_host_model_load(&m, model, &err)) return fail(err.msg);
  int rc = frames ? run_frames(&m, &prec, precision, frames, out, dump) : run_tensors(&m, &prec, num_inputs, inputs, out);
  report_numerics(&m);
  if (show_time && tensor_frames) printf("full frame: %.2f ms/frame over %d frames\n", tensor_ms / tensor_frames, tensor_frames);
  if (gaze.ready && gaze.f.frames) print_gaze_time(&gaze.f);
  if (gaze.ready) fv_foveated_free(&gaze.f);
  if (gaze.file) fclose(gaze.file);
  fv_host_model_free(&m);
  return rc;
}
