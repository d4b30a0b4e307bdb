/* A foveated frame on the host (docs/foveation.md): the same network run on a
 * fixed-size window around the gaze (the foveal path, whose central pixels
 * equal the full frame's bit for bit) and on the frame box-downsampled by a
 * power of two (the periphery), composited with a linear ramp outside the
 * foveal disc.  The integer reference that generated code must reproduce. */
#ifndef FV_HOST_FOVEATE_H
#define FV_HOST_FOVEATE_H

#include "model.h"
#include "../codegen/region.h"
#include "../runtime/platform/foveation.h"

/* What computes a ring outside the foveal disc (docs/foveation.md). */
typedef enum fv_ring_kind {
  FV_RING_NETWORK,  /* a network (the foveal one, or another zoo model) on the frame at 1/scale */
  FV_RING_ATROUS    /* the classical filter (fovea baseline atrous) on the full frame */
} fv_ring_kind;

typedef struct fv_ring_spec {
  fv_ring_kind kind;
  int outer;          /* the ring ends at this radius (frame pixels); the last ring ends at the frame's edge */
  int scale;          /* NETWORK: 1/scale of the frame, a power of two */
  char model[1024];   /* NETWORK: the model; "" for the foveal network */
} fv_ring_spec;

#define FV_MAX_RINGS FV_FOVEA_MAX_RINGS

/* What recurrent state outside the window does: kept as the window last
 * wrote it, or (refresh >= 0) replaced by the first ring's state, upsampled,
 * once no window has written it for more than `state_refresh` frames. */
#define FV_STATE_KEEP (-1)
#define FV_STATE_AUTO (-2)   /* refresh after FV_STATE_REFRESH_FRAMES when ring 0 is the same network, else keep */
#define FV_STATE_REFRESH_FRAMES 2

typedef struct fv_fovea_opts {
  int radius;        /* foveal disc radius, frame pixels: bit-identical inside */
  int blend;         /* ramp width outside each ring's outer radius, pixels */
  int periph_scale;  /* no rings given: one ring, the network at 1/periph_scale (power of two) */
  int state_margin;  /* recurrent state: window pixels next to its inner sides not written back */
  int state_refresh; /* FV_STATE_AUTO, FV_STATE_KEEP, or frames after which unwritten state is fed from ring 0 */
  int num_rings;     /* rings outside the disc, inner first; 0: the periph_scale ring */
  fv_ring_spec rings[FV_MAX_RINGS];
} fv_fovea_opts;

#define FV_FOVEA_DEFAULTS {128, 16, 4, 0, FV_STATE_AUTO, 0, {{0}}}

/* One ring outside the disc at run time. */
typedef struct fv_ring {
  fv_ring_spec spec;
  fv_host_model m;      /* NETWORK */
  int align;            /* NETWORK: its model's size multiple */
  int low_w, low_h;     /* NETWORK: the valid size at 1/scale; run padded to align */
  float **out;          /* per graph output of f->g: the ring's frame-sized result (low or full size) */
  double ms;            /* summed over frames */
} fv_ring;

typedef struct fv_foveated {
  fv_fovea_opts o;
  int frame_w, frame_h;    /* the caller's frame */
  int pad_w, pad_h;        /* padded to the model's size multiple: the full-frame reference's size */
  int align;               /* the model's size multiple (its deepest downsampling) */
  int win_w, win_h;        /* the foveal window, fixed for the run */
  int low_w, low_h;        /* ring 0's valid size when it is a network (the cost model's periphery) */
  int num_rings;
  fv_ring rings[FV_MAX_RINGS];
  fv_graph g;              /* prepared at pad_w x pad_h: regions */
  fv_host_model fov;
  float **state;           /* per state pair of g: the full-frame state (pad size at its scale) */
  int *state_age;          /* per align x align block of the padded frame: frames since a window wrote it */
  fv_window win;           /* the last frame's window */
  double fov_ms, per_ms, rest_ms;  /* summed over frames (per_ms: every ring) */
  int frames;
} fv_foveated;

/* The ring of a pixel at squared distance d2 from the gaze: -1 the disc, k
 * ring k; *w (0..1] the weight of that ring, the rest going to the next one
 * out (the seam ramp). */
int fv_foveated_ring_of(const fv_foveated *f, int64_t d2, float *w);
/* The options checked, the rings of a config (foveate_config.c) among them:
 * their outer radii increasing, each at least a blend past the one inside. */
fv_status fv_fovea_opts_check(const fv_fovea_opts *o, fv_error *err);

/* The geometry only (align, pad, window, periphery sizes; f->g prepared):
 * what the cost model needs.  Free with fv_foveated_free. */
fv_status fv_foveated_plan(fv_foveated *f, const char *model, int frame_w, int frame_h, const fv_fovea_opts *o,
                           fv_error *err);
/* Loads the model three ways for frames of frame_w x frame_h.  prec as fovea run's. */
fv_status fv_foveated_init(fv_foveated *f, const char *model, const fv_run_precision *prec, int frame_w, int frame_h,
                           const fv_fovea_opts *o, fv_error *err);
/* One frame: inputs[i] is graph input i of f->g (NULL for a state input),
 * frame-sized inputs at frame_w x frame_h, others at their graph size.
 * outputs[k] receives graph output k: frame-sized ones at frame_w x frame_h
 * (the composite), others as the foveal run gives them.  out_count[k]: values. */
fv_status fv_foveated_frame(fv_foveated *f, int gx, int gy, const float *const *inputs, float **outputs,
                            fv_error *err);
/* Values of graph output k of a foveated frame (frame-sized: C x frame_h x frame_w). */
int64_t fv_foveated_output_count(const fv_foveated *f, int k, int64_t dims[4]);
/* Whether graph input i is frame-sized (gathered / downsampled) and its channels. */
int fv_foveated_input_frame_sized(const fv_foveated *f, int i);
void fv_foveated_free(fv_foveated *f);

/* The need offsets of one axis (0: x, 1: y) for fv_fovea_place_axis, align
 * entries each, found with fv_region_need and checked against the window
 * this file places at every gaze of the axis (generated foveated code). */
fv_status fv_foveated_need_offsets(fv_foveated *f, int axis, int *need_lo, int *need_hi, fv_error *err);

/* --foveated CONFIG (foveate_config.c; the format is in docs/foveation.md):
 * rings by eccentricity in degrees, converted to frame pixels with the
 * display's degrees per pixel.  Rings the file does not give come from the
 * acuity model.  Errors name the file and line. */
typedef struct fv_fovea_config {
  double deg_per_px;
  double fovea_deg;
  fv_fovea_opts o;   /* resolved to pixels */
} fv_fovea_config;

fv_status fv_fovea_config_read(const char *path, fv_fovea_config *c, fv_error *err);
/* The defaults with no file: the acuity model's rings at deg_per_px. */
void fv_fovea_config_defaults(fv_fovea_config *c, double deg_per_px);

#endif
