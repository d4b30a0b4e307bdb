/* The per-pixel arithmetic of a foveated frame (docs/foveation.md), shared by
 * the integer reference (host_tools/foveate.c) and the generated foveated
 * runner, so that both compute the same bits: the window's origin from the
 * need offsets, the box downsample of a ring's input, the bilinear upsample of
 * its output, the composite of the disc and the rings with their seams, and
 * the refresh of recurrent state that no window wrote.
 * Planes are float32 NCHW; no allocation; sqrtf is the only libm call. */
#ifndef FV_FOVEATION_H
#define FV_FOVEATION_H

#include <stddef.h>
#include <stdint.h>

#include "fovea/model.h"
#include "frame_window.h"

#define FV_FOVEA_MAX_RINGS 4

/* The rings by radius in frame pixels: the disc [0, radius], ring k out to
 * outer[k] (the last one's is ignored: it runs to the frame's edge), and a
 * linear ramp over `blend` pixels outside each of them. */
typedef struct fv_fovea_rings {
  int radius, blend, num_rings;
  int outer[FV_FOVEA_MAX_RINGS];
} fv_fovea_rings;

/* The ring of a pixel at squared distance d2 from the gaze: -1 the disc, k
 * ring k; *w (0..1] the weight of that ring, the rest going to the next one out. */
int fv_fovea_ring_of(const fv_fovea_rings *r, int64_t d2, float *w);

/* One ring's result for the composite: planes of pw x ph floats per channel,
 * of which the valid low_w x low_h are the frame at 1/scale, upsampled
 * bilinearly; or (direct) the frame-sized result itself, read as it is. */
typedef struct fv_fovea_layer {
  const float *data;
  int direct, scale, low_w, low_h, pw, ph;
} fv_fovea_layer;

/* dst (low_w x low_h per channel) = the s x s box means of the frame's pixels,
 * edge boxes over the pixels they hold; low_w = ceil(frame_w / s). */
void fv_fovea_box_down(int channels, const float *src, int frame_w, int frame_h, int s, float *dst);

/* The same, and fv_window_gather(win, channels, src, window) in the same pass
 * (win NULL: none; its frame is src's): the frame is read once for both. */
void fv_fovea_box_down_gather(int channels, const float *src, int frame_w, int frame_h, int s, float *dst,
                              const fv_window *win, float *window);

/* out (channels planes of the frame) = the window's pixels (fov, win->w x
 * win->h per channel) inside the disc around (gx, gy), layers[k] in ring k,
 * the ramps between them. */
void fv_fovea_composite(const fv_fovea_rings *r, const fv_window *win, int gx, int gy, int channels, const float *fov,
                        const fv_fovea_layer *layers, float *out, float *scratch);

/* The floats of the optional scratch of fv_fovea_composite (NULL: none). With
 * it, the pixels beyond every seam are upsampled row by row, separably: the
 * same bits, computed faster. */
size_t fv_fovea_composite_scratch(int channels, int frame_w);

/* The window's origin on one axis, from the need offsets of every phase of
 * the seed against the grid (computed at compile time with fv_region_need):
 * the seed [lo, hi) of the frame needs [lo - need_lo[lo % align], hi +
 * need_hi[hi % align]), clipped to [0, pad).  The origin is the grid point at
 * or below the need, moved in so the window (size) stays inside pad; returns
 * -1 when the need does not fit the window. */
typedef struct fv_fovea_axis {
  int frame, pad, align, size;
  const int *need_lo, *need_hi;  /* align entries each */
} fv_fovea_axis;
int fv_fovea_place_axis(const fv_fovea_axis *a, int gaze, int reach, int *origin);

/* The rect [r[0], r[2]) x [r[1], r[3]) of the padded frame whose state the
 * window writes back: all of it but `margin` pixels along its inner sides
 * (the sides not on the frame's border). */
void fv_fovea_written_rect(const fv_window *win, int pad_w, int pad_h, int margin, int r[4]);

/* Recurrent state refresh, block by block of align x align frame pixels of
 * the bw x bh blocks of the padded frame.  Ages count the frames since a
 * window last wrote all of a block; [x0, x1) x [y0, y1) is what this one wrote. */
void fv_fovea_age_blocks(int *age, int bw, int bh, int align, int x0, int y0, int x1, int y1);

/* State plane set `state` (channels x h x w, at 1/s of the padded frame):
 * every block older than `refresh` frames takes ring 0's state (channels x
 * rh x rw, at 1/ring_scale of the state's scale), nearest upsampled. */
void fv_fovea_refresh_state(const int *age, int bw, int bh, int align, int refresh, int channels, int h, int w, int s,
                            const float *ring_state, int rh, int rw, int ring_scale, float *state);

/* The same on int8 planes, each of ring 0's values v taken as table[(uint8_t)v]
 * (the generated runner's int8 state: its requantization into the window's). */
void fv_fovea_refresh_state_s8(const int *age, int bw, int bh, int align, int refresh, int channels, int h, int w, int s,
                               const int8_t *ring_state, int rh, int rw, int ring_scale, const int8_t table[256],
                               int8_t *state);

/* A compiled foveated configuration (fovea compile --foveated, the
 * generated foveated.c): what the runner (foveated_run.c) needs besides
 * the models.  Recurrent state is the same graph's in every path. */
typedef enum fv_fovea_storage { FV_FOVEA_F32, FV_FOVEA_S8, FV_FOVEA_F16 } fv_fovea_storage;

/* One recurrent state tensor of a path, where its model's state block holds
 * it after a frame (the state the next frame reads). */
typedef struct fv_fovea_state {
  long long offset;            /* bytes into the state block */
  fv_fovea_storage storage;
  float scale;                 /* FV_FOVEA_S8 */
  int zero_point;
  int channels, h, w;
} fv_fovea_state;

/* A path: the network at one size (the window, or a ring at 1/scale run
 * padded to w x h, whose valid part is low_w x low_h). */
typedef struct fv_fovea_path {
  const char *name;
  const fv_model *model;
  int scale, w, h, low_w, low_h;
  const fv_fovea_state *states;  /* num_states of the plan */
} fv_fovea_path;

typedef struct fv_fovea_plan {
  int frame_w, frame_h, pad_w, pad_h, align;
  fv_fovea_rings rings;
  int state_margin;
  int state_refresh;             /* frames; < 0: keep the state no window writes */
  fv_fovea_axis x, y;            /* the window's placement */
  int num_states;
  const int *state_scale;        /* per state: its downscale from the padded frame */
  fv_fovea_path window;
  fv_fovea_path ring[FV_FOVEA_MAX_RINGS];  /* rings.num_rings */
} fv_fovea_plan;

#endif
