/* Image-quality metrics for denoised and defocused frames against a reference.
 *
 * Images are planar float RGB (fv_rgb_view), linear HDR radiance as the EXR
 * frames hold it.  Which space each metric is computed in:
 *
 *   RMSE      raw linear values, all pixels and channels together.  Unbounded
 *             and dominated by bright pixels; reported so HDR energy errors
 *             are not hidden by the tone map.
 *   PSNR      on tone-mapped values in the display range [0,1], peak 1:
 *             10 log10(1 / MSE_tm).  Identical images give +INFINITY.
 *   SSIM      on the same tone-mapped values: Wang et al. 2004 with an 11x11
 *             Gaussian window (sigma 1.5, normalised to sum 1), K1 0.01,
 *             K2 0.03, L 1; the SSIM map is taken only where the whole window
 *             fits ("valid", as Wang's reference code), averaged per channel,
 *             then the three channel means are averaged.
 *   temporal  Chaitanya et al. 2017: mean over pixels and channels of
 *             |(o_t - o_{t-1}) - (r_t - r_{t-1})| on tone-mapped values, i.e.
 *             the L1 distance between the output's and the reference's frame
 *             differences.  It measures flicker the reference does not have.
 *
 * The tone map is fv_tonemap(x) = (x' / (1 + x'))^(1/2.2) with x' = max(x, 0)
 * (Reinhard, then display gamma 2.2); +inf maps to 1.  NaN propagates into
 * every metric, so a broken frame cannot look good.
 *
 * Everything accumulates in double so the numbers do not depend on image size
 * through float rounding. */
#ifndef FV_HOST_METRICS_H
#define FV_HOST_METRICS_H

#include "fovea/status.h"

typedef struct fv_rgb_view {
  int width, height;
  const float *c[3]; /* c[k][y * width + x], k = R, G, B */
} fv_rgb_view;

/* The SSIM window edge; smaller images have no SSIM. */
#define FV_SSIM_WINDOW 11

double fv_tonemap(double x);

/* Each returns FV_ERR_SHAPE when the views differ in size or are empty
 * (and for SSIM, smaller than FV_SSIM_WINDOW in either direction). */
fv_status fv_metric_rmse(const fv_rgb_view *a, const fv_rgb_view *b, double *rmse, fv_error *err);
fv_status fv_metric_psnr(const fv_rgb_view *a, const fv_rgb_view *b, double *psnr_db, fv_error *err);
/* Allocates O(width) scratch per call (FV_ERR_NOMEM if that fails). */
fv_status fv_metric_ssim(const fv_rgb_view *a, const fv_rgb_view *b, double *ssim, fv_error *err);
fv_status fv_metric_temporal(const fv_rgb_view *out_prev, const fv_rgb_view *out,
                             const fv_rgb_view *ref_prev, const fv_rgb_view *ref,
                             double *l1, fv_error *err);

#endif
