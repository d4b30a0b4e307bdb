/* foveated_run: the runner of a foveated compile (fovea compile --foveated,
 * docs/foveation.md), with the I/O of `fovea run --gaze`.
 *   foveated_run --input NAME=FILE.npy ... --out DIR        one frame; DIR/<output>.npy
 *   foveated_run --frames 'GLOB' --out DIR                  each match a directory of <input>.npy;
 *                                                           recurrent state carried; DIR/<frame>/<output>.npy
 *   --gaze X,Y        the gaze in frame pixels (default: the frame's centre)
 *   --gaze-file F     the gaze per frame, one 'X,Y' a line (the last repeats)
 *   --fovea-radius PX the disc's radius instead of the compiled one; its need must fit the
 *                     compiled window (a larger one is an error: recompile with --fovea-radius)
 *   --times           print each frame's wall time, its thread CPU time (cpu_ms) and that
 *                     CPU time per part (each path, gather, state, composite)
 * Each frame prints `foveal region x0,y0,x1,y1`: the window the full network
 * computed, clipped to the frame.  Memory is allocated once at start-up. */
#include <errno.h>
#include <glob.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "fovea/fp16.h"
#include "fovea/kernels.h"
#include "foveation.h"
#include "npy_frame.h"

#define MAX_IO 16
#define MAX_STATES 16

extern const fv_fovea_plan fv_fovea_compiled;  /* foveated.c */

/* A path's model with its memory and its own input and output planes. */
typedef struct path_run {
  const fv_fovea_path *p;
  void *ctx;
  unsigned char *arena, *state;
  float *in[MAX_IO], *out[MAX_IO];
  double ms;
} path_run;

static size_t io_count(const fv_model_io *io) { return (size_t)io->dims[0] * io->dims[1] * io->dims[2] * io->dims[3]; }
static int channels(const fv_model_io *io) { return io->dims[0] * io->dims[1]; }

static void *alloc_floats(size_t n, const char *what) {
  float *p = n < ((size_t)-1) / sizeof(float) ? calloc(n + 1, sizeof(float)) : NULL;
  if (!p) fprintf(stderr, "foveated_run: cannot allocate %s (%zu floats)\n", what, n);
  return p;
}

static double now_ms(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

/* This thread's CPU time: the frame's cost on a loaded machine, where the wall clock counts waiting. */
static double cpu_ms(void) {
  struct timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

static int path_init(path_run *r, const fv_fovea_path *p) {
  const fv_model *m = p->model;
  r->p = p;
  r->ctx = aligned_alloc(m->align, (m->context_size + m->align - 1) / m->align * m->align);
  r->arena = aligned_alloc(m->align, (m->arena_size + m->align - 1) / m->align * m->align);
  r->state = aligned_alloc(m->align, (m->state_size + m->align - 1) / m->align * m->align);
  if (!r->ctx || !r->arena || !r->state || m->num_inputs > MAX_IO || m->num_outputs > MAX_IO || m->init(r->ctx, r->arena, r->state)) {
    fprintf(stderr, "foveated_run: cannot set up the %s path\n", p->name);
    return 1;
  }
  for (int i = 0; i < m->num_inputs; i++)
    if (!(r->in[i] = alloc_floats(io_count(&m->inputs[i]), m->inputs[i].name))) return 1;
  for (int i = 0; i < m->num_outputs; i++)
    if (!(r->out[i] = alloc_floats(io_count(&m->outputs[i]), m->outputs[i].name))) return 1;
  return 0;
}

static int path_run_once(path_run *r) {
  const double t0 = cpu_ms();
  const int rc = r->p->model->run(r->ctx, (const float *const *)r->in, r->out);
  r->ms += cpu_ms() - t0;
  if (rc) fprintf(stderr, "foveated_run: the %s path failed (%d)\n", r->p->name, rc);
  return rc;
}

/* State j of a path as floats, and back, in the storage of its state block. */
static void state_read(const path_run *r, int j, float *dst) {
  const fv_fovea_state *s = &r->p->states[j];
  const size_t n = (size_t)s->channels * s->h * s->w;
  const unsigned char *at = r->state + s->offset;
  if (s->storage == FV_FOVEA_S8) fv_dequantize_s8_ref((const int8_t *)at, n, s->scale, s->zero_point, dst);
  else if (s->storage == FV_FOVEA_F16) fv_f16_to_f32_ref((const uint16_t *)at, n, dst);
  else memcpy(dst, at, n * sizeof *dst);
}

static void state_write(path_run *r, int j, const float *src) {
  const fv_fovea_state *s = &r->p->states[j];
  const size_t n = (size_t)s->channels * s->h * s->w;
  unsigned char *at = r->state + s->offset;
  if (s->storage == FV_FOVEA_S8) fv_quantize_s8_ref(src, n, s->scale, s->zero_point, (int8_t *)at);
  else if (s->storage == FV_FOVEA_F16) fv_f32_to_f16_ref(src, n, (uint16_t *)at);
  else memcpy(at, src, n * sizeof *src);
}

/* The full-frame state as int8 in the window path's own quantization q_w,
 * used when every path stores the state as int8.  The float state is only
 * ever read through q_w (the window's gather), so keeping q_w of each value
 * gives the same bits without the per-frame dequantize and quantize:
 * back[v] = q_w(dq_w(v)) for the window's values, from_ring[v] = q_w(dq_r(v))
 * for the refresh from ring 1's, both indexed by (uint8_t)v. */
typedef struct state_s8 {
  int8_t *full;
  int8_t back[256], from_ring[256];
  int back_identity;  /* back[v] == v for every v: write back by memcpy */
} state_s8;

/* tab[(uint8_t)v] = the value v of `from` requantized into `to`, as the float state would give. */
static void requant_table(const fv_fovea_state *from, const fv_fovea_state *to, int8_t tab[256]) {
  int8_t v[256];
  float f[256];
  for (int i = 0; i < 256; i++) v[i] = (int8_t)(i < 128 ? i : i - 256);
  fv_dequantize_s8_ref(v, 256, from->scale, from->zero_point, f);
  fv_quantize_s8_ref(f, 256, to->scale, to->zero_point, tab);
}

static int clampi(int v, int lo, int hi) { return v < lo ? lo : v > hi ? hi : v; }

/* fv_window_gather on int8 planes. */
static void gather_s8(const fv_window *win, int channels, const int8_t *frame, int8_t *window) {
  const int in0 = clampi(-win->x0, 0, win->w), in1 = clampi(win->frame_w - win->x0, in0, win->w);
  for (int c = 0; c < channels; c++)
    for (int y = 0; y < win->h; y++) {
      const int8_t *src = frame + ((size_t)c * win->frame_h + clampi(win->y0 + y, 0, win->frame_h - 1)) * win->frame_w;
      int8_t *dst = window + ((size_t)c * win->h + y) * win->w;
      for (int x = 0; x < in0; x++) dst[x] = src[0];
      memcpy(dst + in0, src + win->x0 + in0, (size_t)(in1 - in0));
      for (int x = in1; x < win->w; x++) dst[x] = src[win->frame_w - 1];
    }
}

/* What the eager refresh (fv_fovea_refresh_state_s8) would have left in the
 * full-frame state: blocks older than `refresh` frames hold ring 1's last
 * state (table[(uint8_t)v], nearest upsampled by 1 << k), the others their own. */
typedef struct lazy_refresh {
  const int *age;
  int bw, bh, side, refresh, rh, rw, k;
  const int8_t *ring, *table;  /* ring: ring 1's state planes, channels x rh x rw */
} lazy_refresh;

/* Whether block bx of a row of block ages (NULL: below the blocks) is refreshed. */
static int stale(const lazy_refresh *z, const int *ages, int bx) { return ages && bx < z->bw && ages[bx] > z->refresh; }

/* Columns [x0, x1) of state row y of channel c (all inside the plane) into dst, as refreshed. */
static void refreshed_run(const lazy_refresh *z, const int8_t *row, int c, int y, int x0, int x1, int8_t *dst) {
  const int by = y / z->side;
  const int *ages = by < z->bh ? z->age + (size_t)by * z->bw : NULL;
  const int8_t *ring = z->ring + ((size_t)c * z->rh + clampi(y >> z->k, 0, z->rh - 1)) * z->rw;
  for (int x = x0, e; x < x1; x = e) {  /* runs of blocks alike, stale or not */
    const int bx = x / z->side, old = stale(z, ages, bx);
    int b = bx + 1;
    while (b * z->side < x1 && stale(z, ages, b) == old) b++;
    e = b * z->side < x1 ? b * z->side : x1;
    if (!old) memcpy(dst + (x - x0), row + x, (size_t)(e - x));
    else
      for (int u = x; u < e; u++) dst[u - x0] = z->table[(uint8_t)ring[clampi(u >> z->k, 0, z->rw - 1)]];
  }
}

/* Whether columns [x0, x1) of block row by hold no stale block. */
static int all_fresh(const lazy_refresh *z, int by, int x0, int x1) {
  const int *ages = by < z->bh ? z->age + (size_t)by * z->bw : NULL;
  for (int bx = x0 / z->side; bx * z->side < x1; bx++)
    if (stale(z, ages, bx)) return 0;
  return 1;
}

/* gather_s8 from the state as refreshed (z), refreshing only what the window
 * reads; rows whose blocks are all fresh are gather_s8's. */
static void gather_s8_refreshed(const fv_window *win, int channels, const int8_t *frame, const lazy_refresh *z,
                                int8_t *window) {
  const int in0 = clampi(-win->x0, 0, win->w), in1 = clampi(win->frame_w - win->x0, in0, win->w);
  int by = -1, fresh = 0;
  for (int y = 0; y < win->h; y++) {
    const int sy = clampi(win->y0 + y, 0, win->frame_h - 1);
    if (sy / z->side != by) {  /* the columns read: the window's in the frame, and the edges it repeats */
      by = sy / z->side;
      fresh = all_fresh(z, by, win->x0 + in0, win->x0 + in1) && (in0 == 0 || all_fresh(z, by, 0, 1)) &&
              (in1 == win->w || all_fresh(z, by, win->frame_w - 1, win->frame_w));
    }
    for (int c = 0; c < channels; c++) {
      const int8_t *row = frame + ((size_t)c * win->frame_h + sy) * win->frame_w;
      int8_t *dst = window + ((size_t)c * win->h + y) * win->w, edge;
      if (fresh) {
        memcpy(dst + in0, row + win->x0 + in0, (size_t)(in1 - in0));
        memset(dst, row[0], (size_t)in0), memset(dst + in1, row[win->frame_w - 1], (size_t)(win->w - in1));
        continue;
      }
      refreshed_run(z, row, c, sy, win->x0 + in0, win->x0 + in1, dst + in0);
      if (in0 > 0) refreshed_run(z, row, c, sy, 0, 1, &edge), memset(dst, edge, (size_t)in0);
      if (in1 < win->w) {
        refreshed_run(z, row, c, sy, win->frame_w - 1, win->frame_w, &edge);
        memset(dst + in1, edge, (size_t)(win->w - in1));
      }
    }
  }
}

/* fv_window_scatter on int8 planes, each value through tab (NULL: as it is). */
static void scatter_s8(const fv_window *win, int channels, const int8_t *window, const int8_t *tab, int8_t *frame, int x0,
                       int y0, int x1, int y1) {
  const int wx1 = win->x0 + win->w < win->frame_w ? win->x0 + win->w : win->frame_w;
  const int wy1 = win->y0 + win->h < win->frame_h ? win->y0 + win->h : win->frame_h;
  const int wx0 = win->x0 > 0 ? win->x0 : 0, wy0 = win->y0 > 0 ? win->y0 : 0;
  x0 = x0 > wx0 ? x0 : wx0, x1 = x1 < wx1 ? x1 : wx1;
  y0 = y0 > wy0 ? y0 : wy0, y1 = y1 < wy1 ? y1 : wy1;
  if (x0 >= x1 || y0 >= y1) return;
  for (int c = 0; c < channels; c++)
    for (int y = y0; y < y1; y++) {
      int8_t *dst = frame + ((size_t)c * win->frame_h + y) * win->frame_w + x0;
      const int8_t *src = window + ((size_t)c * win->h + (y - win->y0)) * win->w + (x0 - win->x0);
      if (!tab) memcpy(dst, src, (size_t)(x1 - x0));
      else
        for (int x = 0; x < x1 - x0; x++) dst[x] = tab[(uint8_t)src[x]];
    }
}

/* Everything a frame needs, allocated once. */
typedef struct foveated {
  const fv_fovea_plan *plan;
  fv_fovea_rings rings;
  path_run window, ring[FV_FOVEA_MAX_RINGS];
  float *frame_in[MAX_IO], *frame_out[MAX_IO];
  float *state[MAX_STATES];   /* the full-frame state, at each state's scale of the padded frame */
  state_s8 *s8;               /* instead of state[] when every path stores the state as int8 */
  float *buf, *low;           /* one state plane set; one ring input at 1/S */
  float *scratch;             /* the composite's (fv_fovea_composite_scratch) */
  int *age;
  int ring_ran;               /* ring 1 has run: its state block holds what the refresh reads */
  int pending;                /* the window's state block holds the last frame's state, not yet written back */
  int pending_rect[4];        /* ... from pending_win, to this rect of the padded frame */
  fv_window win, pending_win;
  double gather_ms, state_ms, composite_ms;  /* summed over frames: the work around the paths */
} foveated;

/* Whether the full-frame state can be int8 (state_s8): every state stored as
 * int8 by the window and, where the refresh reads it, by ring 1. */
static int states_all_s8(const fv_fovea_plan *plan) {
  const int ring = plan->rings.num_rings && plan->state_refresh >= 0;
  for (int j = 0; j < plan->num_states; j++)
    if (plan->window.states[j].storage != FV_FOVEA_S8 || (ring && plan->ring[0].states[j].storage != FV_FOVEA_S8))
      return 0;
  return plan->num_states > 0;
}

/* State j's int8 full-frame plane, starting as q_w(0) (the float state starts at zero), and its tables. */
static int state_s8_init(state_s8 *t, const fv_fovea_plan *plan, int j) {
  const fv_fovea_state *ws = &plan->window.states[j];
  const int s = plan->state_scale[j];
  const size_t n = (size_t)ws->channels * (plan->pad_h / s) * (plan->pad_w / s);  /* as the float state's */
  const float zero = 0;
  int8_t q0;
  if (!(t->full = malloc(n + 1))) return fprintf(stderr, "foveated_run: cannot allocate the state (%zu bytes)\n", n), 1;
  fv_quantize_s8_ref(&zero, 1, ws->scale, ws->zero_point, &q0);
  memset(t->full, q0, n);
  requant_table(ws, ws, t->back);
  t->back_identity = 1;
  for (int i = 0; i < 256; i++) t->back_identity &= t->back[i] == (int8_t)(i < 128 ? i : i - 256);
  if (plan->rings.num_rings && plan->state_refresh >= 0) requant_table(&plan->ring[0].states[j], ws, t->from_ring);
  return 0;
}

static int foveated_init(foveated *f, const fv_fovea_plan *plan) {
  memset(f, 0, sizeof *f);
  f->plan = plan, f->rings = plan->rings;
  const fv_model *m = plan->window.model;
  if (plan->num_states > MAX_STATES || path_init(&f->window, &plan->window)) return 1;
  for (int j = 0; j < plan->rings.num_rings; j++)
    if (path_init(&f->ring[j], &plan->ring[j])) return 1;
  const size_t frame = (size_t)plan->frame_w * plan->frame_h;
  size_t most = 1;
  for (int i = 0; i < m->num_inputs; i++) {
    if (!(f->frame_in[i] = alloc_floats(channels(&m->inputs[i]) * frame, m->inputs[i].name))) return 1;
    for (int j = 0; j < plan->rings.num_rings; j++) {
      const size_t low = (size_t)channels(&m->inputs[i]) * plan->ring[j].low_w * plan->ring[j].low_h;
      most = low > most ? low : most;
    }
  }
  for (int i = 0; i < m->num_outputs; i++)
    if (!(f->frame_out[i] = alloc_floats(channels(&m->outputs[i]) * frame, m->outputs[i].name))) return 1;
  size_t state_most = 1;
  if (states_all_s8(plan) && !(f->s8 = calloc((size_t)plan->num_states, sizeof *f->s8))) return 1;
  for (int j = 0; j < plan->num_states; j++) {
    const int s = plan->state_scale[j];
    const fv_fovea_state *ws = &plan->window.states[j];
    const size_t n = (size_t)ws->channels * (plan->pad_h / s) * (plan->pad_w / s);
    if (f->s8 ? state_s8_init(&f->s8[j], plan, j) : !(f->state[j] = alloc_floats(n, "the state"))) return 1;
    const fv_fovea_path *paths[2] = {&plan->window, &plan->ring[0]};  /* the refresh reads ring 1's */
    for (int k = 0; k < (plan->rings.num_rings ? 2 : 1); k++) {
      const size_t n = (size_t)paths[k]->states[j].channels * paths[k]->states[j].h * paths[k]->states[j].w;
      state_most = n > state_most ? n : state_most;
    }
  }
  const size_t blocks = (size_t)(plan->pad_w / plan->align) * (plan->pad_h / plan->align);
  if (!(f->buf = alloc_floats(state_most, "the state buffer")) || !(f->low = alloc_floats(most, "the ring input")) ||
      !(f->age = calloc(blocks + 1, sizeof *f->age)))
    return 1;
  int out_most = 1;
  for (int i = 0; i < m->num_outputs; i++)
    if (channels(&m->outputs[i]) > out_most) out_most = channels(&m->outputs[i]);
  if (!(f->scratch = alloc_floats(fv_fovea_composite_scratch(out_most, plan->frame_w), "the composite's scratch")))
    return 1;
  for (size_t b = 0; b < blocks; b++) f->age[b] = 1 << 20;  /* never written: older than any refresh */
  return 0;
}

/* Whether the refresh is done lazily, at the gather (gather_s8_refreshed),
 * instead of over every stale block of the frame: with the int8 full-frame
 * state.  Ring 1's state block still holds the last frame's state then. */
static int refresh_lazily(const foveated *f) {
  return f->s8 && f->plan->rings.num_rings && f->plan->state_refresh >= 0;
}

static lazy_refresh lazy_of(const foveated *f, int j) {
  const fv_fovea_plan *plan = f->plan;
  const fv_fovea_state *rs = &plan->ring[0].states[j];
  int k = 0;
  while ((1 << k) < plan->ring[0].scale) k++;
  return (lazy_refresh){f->age, plan->pad_w / plan->align, plan->pad_h / plan->align, plan->align / plan->state_scale[j],
                        plan->state_refresh, rs->h, rs->w, k, (const int8_t *)(f->ring[0].state + rs->offset),
                        f->s8[j].from_ring};
}

/* State j's window: the foveal window at the state's scale of the padded frame. */
static fv_window state_window_of(const foveated *f, const fv_window *win, int j) {
  const int s = f->plan->state_scale[j];
  return (fv_window){win->x0 / s, win->y0 / s, win->w / s, win->h / s, f->plan->pad_w / s, f->plan->pad_h / s};
}

static fv_window state_window(const foveated *f, int j) { return state_window_of(f, &f->win, j); }

/* The int8 window state (as written by a window at win) into the full-frame state, over rect r. */
static void scatter_state_s8(foveated *f, const fv_window *win, const int r[4]) {
  const fv_fovea_plan *plan = f->plan;
  for (int j = 0; j < plan->num_states; j++) {
    const int s = plan->state_scale[j];
    const fv_window sw = state_window_of(f, win, j);
    const state_s8 *t = &f->s8[j];
    scatter_s8(&sw, plan->window.states[j].channels, (const int8_t *)(f->window.state + plan->window.states[j].offset),
               t->back_identity ? NULL : t->back, t->full, r[0] / s, r[1] / s, r[2] / s, r[3] / s);
  }
}

/* Whether the write-back of the int8 state can wait for the next frame: the
 * window's values are written back as they are (every back table the
 * identity), and only the gather reads the full-frame state (the refresh is
 * lazy or none), so it can be done just before a gather that needs it. */
static int write_back_deferred(const foveated *f) {
  if (!f->s8 || (f->plan->state_refresh >= 0 && !refresh_lazily(f))) return 0;
  for (int j = 0; j < f->plan->num_states; j++)
    if (!f->s8[j].back_identity) return 0;
  return 1;
}

/* Before the gather of the int8 state: whether the window's state block
 * already holds what the gather would read (the window has not moved, and
 * the last frame wrote all of it back, so every block of it is fresh), else
 * the write-back left pending done now. */
static int state_in_place(foveated *f) {
  if (!f->pending) return 0;
  const fv_window *p = &f->pending_win;
  const int *r = f->pending_rect;
  f->pending = 0;
  const int a = f->plan->align, blocks = p->x0 % a == 0 && p->y0 % a == 0 && p->w % a == 0 && p->h % a == 0;
  if (p->x0 == f->win.x0 && p->y0 == f->win.y0 && blocks && r[0] <= p->x0 && r[1] <= p->y0 && r[2] >= p->x0 + p->w &&
      r[3] >= p->y0 + p->h)
    return 1;  /* whole blocks, all written: none stale */
  scatter_state_s8(f, p, r);
  return 0;
}

/* The window's state out into the full-frame state, then the refresh of what
 * no window wrote from ring 0's (foveation.h). */
static void write_back_state(foveated *f) {
  const fv_fovea_plan *plan = f->plan;
  if (!plan->num_states) return;
  int r[4];
  fv_fovea_written_rect(&f->win, plan->pad_w, plan->pad_h, plan->state_margin, r);
  if (f->s8 && write_back_deferred(f)) {
    f->pending = 1, f->pending_win = f->win;
    memcpy(f->pending_rect, r, sizeof f->pending_rect);
  } else if (f->s8) scatter_state_s8(f, &f->win, r);
  for (int j = 0; j < plan->num_states && !f->s8; j++) {
    const int s = plan->state_scale[j];
    const fv_window sw = state_window(f, j);
    state_read(&f->window, j, f->buf);
    fv_window_scatter(&sw, plan->window.states[j].channels, f->buf, f->state[j], r[0] / s, r[1] / s, r[2] / s, r[3] / s);
  }
  const int a = plan->align, bw = plan->pad_w / a, bh = plan->pad_h / a;
  fv_fovea_age_blocks(f->age, bw, bh, a, r[0], r[1], r[2], r[3]);
  if (plan->state_refresh < 0) return;
  if (refresh_lazily(f)) {
    f->ring_ran = 1;
    return;
  }
  for (int j = 0; j < plan->num_states; j++) {
    const fv_fovea_state *rs = &plan->ring[0].states[j];
    if (f->s8) {
      fv_fovea_refresh_state_s8(f->age, bw, bh, a, plan->state_refresh, rs->channels, plan->pad_h / plan->state_scale[j],
                                plan->pad_w / plan->state_scale[j], plan->state_scale[j],
                                (const int8_t *)(f->ring[0].state + rs->offset), rs->h, rs->w, plan->ring[0].scale,
                                f->s8[j].from_ring, f->s8[j].full);
      continue;
    }
    state_read(&f->ring[0], j, f->buf);
    fv_fovea_refresh_state(f->age, bw, bh, a, plan->state_refresh, rs->channels, plan->pad_h / plan->state_scale[j],
                           plan->pad_w / plan->state_scale[j], plan->state_scale[j], f->buf, rs->h, rs->w,
                           plan->ring[0].scale, f->state[j]);
  }
}

/* One frame of frame_in at gaze (gx, gy) into frame_out. */
static int foveated_frame(foveated *f, int gx, int gy) {
  const fv_fovea_plan *plan = f->plan;
  const fv_model *m = plan->window.model;
  int x0, y0;
  const int reach = f->rings.radius + f->rings.blend;
  if (fv_fovea_place_axis(&plan->x, gx, reach, &x0) || fv_fovea_place_axis(&plan->y, gy, reach, &y0)) {
    fprintf(stderr, "foveated_run: gaze %d,%d needs more than the %dx%d window\n", gx, gy, plan->window.w, plan->window.h);
    return 2;
  }
  f->win = (fv_window){x0, y0, plan->window.w, plan->window.h, plan->frame_w, plan->frame_h};
  double t0 = cpu_ms();
  for (int i = 0; i < m->num_inputs; i++) {
    if (!f->rings.num_rings) {
      fv_window_gather(&f->win, channels(&m->inputs[i]), f->frame_in[i], f->window.in[i]);
      continue;
    }
    /* ring 1's box means and the window's gather in one pass over the frame */
    const path_run *r = &f->ring[0];
    const fv_window lw = {0, 0, r->p->w, r->p->h, r->p->low_w, r->p->low_h};  /* padded by edge repeat */
    fv_fovea_box_down_gather(channels(&m->inputs[i]), f->frame_in[i], plan->frame_w, plan->frame_h, r->p->scale, f->low,
                             &f->win, f->window.in[i]);
    fv_window_gather(&lw, channels(&m->inputs[i]), f->low, r->in[i]);
  }
  const int in_place = f->s8 && state_in_place(f);
  for (int j = 0; j < plan->num_states && !in_place; j++) {
    const fv_window sw = state_window(f, j);
    if (f->s8) {
      int8_t *block = (int8_t *)(f->window.state + plan->window.states[j].offset);
      if (f->ring_ran) {
        const lazy_refresh z = lazy_of(f, j);
        gather_s8_refreshed(&sw, plan->window.states[j].channels, f->s8[j].full, &z, block);
      } else gather_s8(&sw, plan->window.states[j].channels, f->s8[j].full, block);
      continue;
    }
    fv_window_gather(&sw, plan->window.states[j].channels, f->state[j], f->buf);
    state_write(&f->window, j, f->buf);
  }
  f->gather_ms += cpu_ms() - t0;
  if (path_run_once(&f->window)) return 1;
  for (int k = 0; k < f->rings.num_rings; k++) {
    path_run *r = &f->ring[k];
    t0 = cpu_ms();
    for (int i = 0; i < m->num_inputs && k > 0; i++) {  /* ring 1's: with the window's gather */
      const fv_window lw = {0, 0, r->p->w, r->p->h, r->p->low_w, r->p->low_h};  /* padded by edge repeat */
      fv_fovea_box_down(channels(&m->inputs[i]), f->frame_in[i], plan->frame_w, plan->frame_h, r->p->scale, f->low);
      fv_window_gather(&lw, channels(&m->inputs[i]), f->low, r->in[i]);
    }
    f->gather_ms += cpu_ms() - t0;
    if (path_run_once(r)) return 1;
  }
  t0 = cpu_ms();
  write_back_state(f);
  const double t1 = cpu_ms();
  f->state_ms += t1 - t0;
  for (int o = 0; o < m->num_outputs; o++) {
    fv_fovea_layer layers[FV_FOVEA_MAX_RINGS];
    for (int k = 0; k < f->rings.num_rings; k++) {
      const fv_fovea_path *p = f->ring[k].p;
      layers[k] = (fv_fovea_layer){f->ring[k].out[o], 0, p->scale, p->low_w, p->low_h, p->w, p->h};
    }
    fv_fovea_composite(&f->rings, &f->win, gx, gy, channels(&m->outputs[o]), f->window.out[o], layers, f->frame_out[o],
                       f->scratch);
  }
  f->composite_ms += cpu_ms() - t1;
  return 0;
}

static int load_input(const fv_model_io *io, size_t count, const char *path, float *dst) {
  fv_npy_info info;
  fv_error err = {0};
  if (fv_npy_load(path, dst, count * sizeof(float), &info, &err)) {
    fprintf(stderr, "foveated_run: %s\n", err.msg);
    return 1;
  }
  if (info.dtype != FV_NPY_F32 || info.bytes != count * sizeof(float)) {
    fprintf(stderr, "foveated_run: %s: input \"%s\" needs %zu float32 values (the whole frame)\n", path, io->name, count);
    return 1;
  }
  return 0;
}

static int save_outputs(const foveated *f, const char *dir) {
  const fv_model *m = f->plan->window.model;
  if (mkdir(dir, 0777) && errno != EEXIST) {
    fprintf(stderr, "foveated_run: %s: cannot create: %s\n", dir, strerror(errno));
    return 1;
  }
  for (int i = 0; i < m->num_outputs; i++) {
    const int64_t dims[4] = {m->outputs[i].dims[0], m->outputs[i].dims[1], f->plan->frame_h, f->plan->frame_w};
    char path[4096];
    fv_error err = {0};
    snprintf(path, sizeof path, "%s/%s.npy", dir, m->outputs[i].name);
    if (fv_npy_save(path, FV_NPY_F32, dims, 4, f->frame_out[i], &err)) {
      fprintf(stderr, "foveated_run: %s\n", err.msg);
      return 1;
    }
  }
  return 0;
}

/* "X,Y" inside the frame, else -1. */
static int parse_gaze(const char *s, const fv_fovea_plan *plan, int *x, int *y) {
  char tail;
  if (sscanf(s, "%d,%d%c", x, y, &tail) != 2 && sscanf(s, "%d %d%c", x, y, &tail) != 2) return -1;
  return *x < 0 || *y < 0 || *x >= plan->frame_w || *y >= plan->frame_h ? -1 : 0;
}

/* The gaze of the next frame: the next line of the gaze file, else the last. */
static int next_gaze(FILE *file, const fv_fovea_plan *plan, int frame, int *x, int *y) {
  char line[256];
  if (!file || !fgets(line, sizeof line, file)) return 0;
  line[strcspn(line, "\r\n")] = 0;
  if (parse_gaze(line, plan, x, y)) {
    fprintf(stderr, "foveated_run: --gaze-file: line %d: expected X,Y inside the %dx%d frame\n", frame + 1, plan->frame_w,
            plan->frame_h);
    return 2;
  }
  return 0;
}

static const char *usage =
    "usage: foveated_run --input NAME=FILE.npy ... | --frames 'GLOB'  --out DIR\n"
    "                    [--gaze X,Y | --gaze-file F] [--fovea-radius PX] [--times]\n";

int main(int argc, char **argv) {
  const fv_fovea_plan *plan = &fv_fovea_compiled;
  const fv_model *m = plan->window.model;
  const char *out = NULL, *frames = NULL, *given[MAX_IO] = {0};
  int gx = plan->frame_w / 2, gy = plan->frame_h / 2, times = 0;
  FILE *gaze_file = NULL;
  static foveated f;  /* large: not on the stack */
  int radius = plan->rings.radius;
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
    if (!strcmp(a, "--help")) return fputs(usage, stdout), 0;
    if (!strcmp(a, "--times")) times = 1;
    else if (!v) return fprintf(stderr, "foveated_run: unexpected argument '%s'\n%s", a, usage), 2;
    else if (!strcmp(a, "--out")) out = argv[++i];
    else if (!strcmp(a, "--frames")) frames = argv[++i];
    else if (!strcmp(a, "--gaze")) {
      if (parse_gaze(argv[++i], plan, &gx, &gy))
        return fprintf(stderr, "foveated_run: --gaze %s: expected X,Y inside the %dx%d frame\n", v, plan->frame_w, plan->frame_h), 2;
    } else if (!strcmp(a, "--gaze-file")) {
      if (!(gaze_file = fopen(argv[++i], "r")))
        return fprintf(stderr, "foveated_run: --gaze-file %s: %s\n", v, strerror(errno)), 2;
    } else if (!strcmp(a, "--fovea-radius")) {
      char *end;
      radius = (int)strtol(argv[++i], &end, 10);
      const int inner_ring = plan->rings.num_rings > 1 ? plan->rings.outer[0] : 1 << 30;
      if (*end || radius < 1 || radius + plan->rings.blend > inner_ring)
        return fprintf(stderr, "foveated_run: --fovea-radius %s: expected 1 to %d px (the first ring's radius less the blend)\n",
                       v, inner_ring - plan->rings.blend), 2;
    } else if (!strcmp(a, "--input")) {
      const char *eq = strchr(argv[++i], '=');
      int k = -1;
      for (int j = 0; eq && j < m->num_inputs; j++)
        if ((size_t)(eq - v) == strlen(m->inputs[j].name) && !strncmp(v, m->inputs[j].name, (size_t)(eq - v))) k = j;
      if (k < 0) return fprintf(stderr, "foveated_run: --input %s: no such input\n", v), 2;
      given[k] = eq + 1;
    } else return fprintf(stderr, "foveated_run: unexpected argument '%s'\n%s", a, usage), 2;
  }
  if (!out) return fputs(usage, stderr), 2;
  if (foveated_init(&f, plan)) return 1;
  f.rings.radius = radius;
  glob_t gl = {0};
  size_t num_frames = 1;
  if (frames) {
    if (glob(frames, GLOB_ONLYDIR, NULL, &gl) || !gl.gl_pathc)
      return fprintf(stderr, "foveated_run: %s: no frame directories match\n", frames), 1;
    num_frames = gl.gl_pathc;
  }
  if (mkdir(out, 0777) && errno != EEXIST) return fprintf(stderr, "foveated_run: %s: cannot create: %s\n", out, strerror(errno)), 1;
  int rc = 0;
  double total = 0;
  for (size_t n = 0; n < num_frames && !rc; n++) {
    for (int i = 0; i < m->num_inputs && !rc; i++) {
      char path[4096];
      if (frames) snprintf(path, sizeof path, "%s/%s.npy", gl.gl_pathv[n], m->inputs[i].name);
      else if (given[i]) snprintf(path, sizeof path, "%s", given[i]);
      else {
        fprintf(stderr, "foveated_run: input \"%s\" not given\n", m->inputs[i].name);
        rc = 2;
        break;
      }
      rc = load_input(&m->inputs[i], (size_t)channels(&m->inputs[i]) * plan->frame_w * plan->frame_h, path, f.frame_in[i]);
    }
    if (!rc) rc = next_gaze(gaze_file, plan, (int)n, &gx, &gy);
    const double t0 = now_ms(), cpu0 = cpu_ms(), w0 = f.window.ms, r0 = f.ring[0].ms, g0 = f.gather_ms, s0 = f.state_ms;
    const double c0 = f.composite_ms;
    if (!rc) rc = foveated_frame(&f, gx, gy);
    if (rc) break;
    total += now_ms() - t0;
    const int x1 = f.win.x0 + f.win.w, y1 = f.win.y0 + f.win.h;
    printf("foveal region %d,%d,%d,%d\n", f.win.x0, f.win.y0, x1 < plan->frame_w ? x1 : plan->frame_w,
           y1 < plan->frame_h ? y1 : plan->frame_h);
    if (times)
      printf("time_ms %.4f window %.4f ring1 %.4f gather %.4f state %.4f composite %.4f cpu_ms %.4f\n", now_ms() - t0,
             f.window.ms - w0, f.ring[0].ms - r0, f.gather_ms - g0, f.state_ms - s0, f.composite_ms - c0, cpu_ms() - cpu0);
    char dir[4096];
    const char *base = frames ? strrchr(gl.gl_pathv[n], '/') : NULL;
    if (frames) snprintf(dir, sizeof dir, "%s/%s", out, base ? base + 1 : gl.gl_pathv[n]);
    else snprintf(dir, sizeof dir, "%s", out);
    rc = save_outputs(&f, dir);
  }
  if (!rc) {
    printf("%s foveated: %zu frames, %.3f ms/frame: window %dx%d %.3f ms", m->name, num_frames, total / num_frames,
           plan->window.w, plan->window.h, f.window.ms / num_frames);
    for (int k = 0; k < f.rings.num_rings; k++)
      printf(", ring %d (1/%d) %.3f ms", k + 1, plan->ring[k].scale, f.ring[k].ms / num_frames);
    printf("; gather and box means %.3f ms, state %.3f ms, composite %.3f ms\n", f.gather_ms / num_frames,
           f.state_ms / num_frames, f.composite_ms / num_frames);
  }
  if (frames) globfree(&gl);
  if (gaze_file) fclose(gaze_file);
  return rc;
}
