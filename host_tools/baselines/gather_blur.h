/* Classical depth-aware gather defocus blur from an all-in-focus RGB-D frame:
 * the baseline the DeepFocus network is measured against.
 *
 * Circle of confusion.  The camera is the thin-lens model renderers use
 * (Cycles, pbrt): a pinhole's field of view (focal length f over a sensor of
 * width S, fitted horizontally to the image width W), a lens disk of radius
 * A, and focus distance z_f.  A point at depth z then spreads over a disk of
 * radius, in pixels,
 *     r(z) = A * |1/z - 1/z_f| * W * f / S
 * (the lens offset L moves the point's image by L * (1/z_f - 1/z) in units of
 * the normalised image plane, and W f / S pixels is one such unit).  The
 * textbook sensor-side formula, A f |z - z_f| / (z (z_f - f)), differs by the
 * factor z_f / (z_f - f), under 10% for the DeepFocus camera (20 mm lens)
 * focused beyond 0.2 m.  Depths, z_f and A share one unit (metres in the
 * fixtures).  r is clamped to max_radius_px.
 *
 * Gather ("scatter as gather").  Every pixel q is treated as a uniform disk
 * of radius r_q; output pixel p averages the disks that cover it:
 *     out_p = sum_q w_pq c_q / sum_q w_pq,
 *     w_pq  = clamp(r'_q + 0.5 - |p - q|, 0, 1) / max(r'_q, 0.5)^2
 * (the clamp anti-aliases the disk edge over one pixel; the 1/r^2 spreads
 * each sample's energy over its disk, so a sharp pixel is not washed out by
 * a wide blur behind it).  The depth-aware part: a sample behind p cannot
 * spread further over p than p's own blur, r'_q = min(r_q, r_p) when
 * z_q > z_p, and r'_q = r_q otherwise.  So a blurred background does not
 * bleed over an in-focus foreground, while a blurred foreground still
 * spreads over what lies behind it.  With every r below half a pixel
 * (aperture 0) the image is copied unchanged.
 * What it cannot do: show what the lens sees behind foreground edges (the
 * frame has no hidden layers), or lens effects beyond the disk (vignetting,
 * aperture blades, chromatic aberration).
 *
 * The caller owns every buffer; nothing is allocated and nothing is global. */
#ifndef FV_BASELINE_GATHER_BLUR_H
#define FV_BASELINE_GATHER_BLUR_H

#include <stddef.h>

#include "fovea/status.h"

typedef struct fv_thin_lens {
  double focus_distance;  /* z_f, scene units (m) */
  double aperture_radius; /* A, scene units (m) */
  double focal_length_mm; /* f */
  double sensor_width_mm; /* S */
} fv_thin_lens;

typedef struct fv_gather_params {
  int max_radius_px; /* CoC clamp, 1..64; 32 by default */
} fv_gather_params;

void fv_gather_defaults(fv_gather_params *p);

/* CoC radius in pixels for depth z in an image `width` pixels wide, before
 * the clamp.  Depth that is not finite or not positive gives 0. */
double fv_coc_radius_px(const fv_thin_lens *lens, double z, int width);

/* Floats of scratch fv_gather_blur needs (the per-pixel CoC); 0 on overflow. */
size_t fv_gather_scratch_floats(int width, int height);

/* Blurs color (width*height per plane) into out (must not alias color).
 * FV_ERR_ARG on bad sizes, lens or parameters. */
fv_status fv_gather_blur(int width, int height, const float *const color[3], const float *depth,
                         const fv_thin_lens *lens, const fv_gather_params *p, float *scratch,
                         float *const out[3], fv_error *err);

#endif
