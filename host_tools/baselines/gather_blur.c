/* Depth-aware gather defocus blur; the model and the weights are in gather_blur.h. */
#include "gather_blur.h"

#include <math.h>
#include <stdint.h>
#include <string.h>

void fv_gather_defaults(fv_gather_params *p) { p->max_radius_px = 32; }

double fv_coc_radius_px(const fv_thin_lens *lens, double z, int width) {
  if (!(isfinite(z) && z > 0.0)) return 0.0;
  const double px_per_unit = (double)width * lens->focal_length_mm / lens->sensor_width_mm;
  return lens->aperture_radius * fabs(1.0 / z - 1.0 / lens->focus_distance) * px_per_unit;
}

size_t fv_gather_scratch_floats(int width, int height) {
  if (width <= 0 || height <= 0) return 0;
  const size_t n = (size_t)width * (size_t)height;
  return n / (size_t)width == (size_t)height ? n : 0;
}

static fv_status check_args(int width, int height, const float *const color[3],
                            const float *depth, const fv_thin_lens *lens,
                            const fv_gather_params *p, const float *scratch,
                            float *const out[3], fv_error *err) {
  if (!fv_gather_scratch_floats(width, height))
    return fv_fail(err, FV_ERR_ARG, "gather: bad image size %dx%d", width, height);
  if (!color[0] || !color[1] || !color[2] || !depth || !scratch || !out[0] || !out[1] || !out[2])
    return fv_fail(err, FV_ERR_ARG, "gather: missing color, depth, scratch or output plane");
  if (!(lens->focus_distance > 0 && isfinite(lens->focus_distance)) ||
      !(lens->aperture_radius >= 0 && isfinite(lens->aperture_radius)) ||
      !(lens->focal_length_mm > 0) || !(lens->sensor_width_mm > 0))
    return fv_fail(err, FV_ERR_ARG,
                   "gather: bad lens (focus distance %g, aperture radius %g, focal length %g mm, "
                   "sensor width %g mm)",
                   lens->focus_distance, lens->aperture_radius, lens->focal_length_mm,
                   lens->sensor_width_mm);
  if (p->max_radius_px < 1 || p->max_radius_px > 64)
    return fv_fail(err, FV_ERR_ARG, "gather: max radius %d px out of range 1..64",
                   p->max_radius_px);
  return FV_OK;
}

/* How much of the pixel at distance d a disk of radius r covers: 1 inside,
 * 0 outside, a one-pixel linear ramp across the edge (anti-aliasing). */
static float disk_cover(float r, float d) { return fminf(fmaxf(r + 0.5f - d, 0.0f), 1.0f); }

/* Radii are quantised to 1/LUT_STEPS px for the normalisation table. */
#define LUT_STEPS 8
#define LUT_SIZE (64 * LUT_STEPS + 2)

/* norm[k] = sum of disk_cover over the pixel grid for r = k / LUT_STEPS: the
 * total a disk spreads, so each sample's weights over the pixels it covers
 * sum to 1 (energy conservation), also for disks of a pixel or less. */
static void disk_norms(float rmax, float *norm) {
  const int kmax = (int)ceilf(rmax * LUT_STEPS) + 1;
  for (int k = 0; k <= kmax && k < LUT_SIZE; k++) {
    const float r = (float)k / LUT_STEPS;
    const int reach = (int)ceilf(r + 0.5f);
    double sum = 0.0;
    for (int dy = -reach; dy <= reach; dy++)
      for (int dx = -reach; dx <= reach; dx++)
        sum += disk_cover(r, sqrtf((float)(dx * dx + dy * dy)));
    norm[k] = (float)sum;
  }
}

/* Weight of a disk of radius r at distance d, its total normalised to 1. */
static float disk_weight(const float *norm, float r, float d) {
  const float cover = disk_cover(r, d);
  if (cover == 0.0f) return 0.0f;
  const float x = r * LUT_STEPS;
  const int k = (int)x;
  const float t = x - (float)k;
  return cover / ((1.0f - t) * norm[k] + t * norm[k + 1]);
}

/* Non-finite or non-positive depth (a hole) sorts behind everything, so it
 * never spreads over real geometry. */
static float sort_depth(float z) { return (isfinite(z) && z > 0.0f) ? z : INFINITY; }

fv_status fv_gather_blur(int width, int height, const float *const color[3], const float *depth,
                         const fv_thin_lens *lens, const fv_gather_params *p, float *scratch,
                         float *const out[3], fv_error *err) {
  fv_status st = check_args(width, height, color, depth, lens, p, scratch, out, err);
  if (st) return st;
  const size_t n = (size_t)width * (size_t)height;
  float *coc = scratch;
  float rmax = 0.0f;
  for (size_t i = 0; i < n; i++) {
    const double r = fv_coc_radius_px(lens, depth[i], width);
    coc[i] = (float)fmin(r, (double)p->max_radius_px);
    rmax = fmaxf(rmax, coc[i]);
  }
  if (rmax < 0.5f) { /* nothing blurs: exact identity, not a renormalised one */
    for (int k = 0; k < 3; k++) memcpy(out[k], color[k], n * sizeof(float));
    return FV_OK;
  }
  float norm[LUT_SIZE];
  disk_norms(rmax, norm);
  /* A disk of radius r reaches pixels up to r + 0.5 away. */
  const int reach = (int)ceilf(rmax + 0.5f);
  for (int y = 0; y < height; y++)
    for (int x = 0; x < width; x++) {
      const size_t i = (size_t)y * (size_t)width + (size_t)x;
      const float rp = coc[i], zp = sort_depth(depth[i]);
      /* Two layers: disks in front of p (they occlude it with their
       * coverage alpha), and p's own surface and what lies behind it. */
      double front[3] = {0, 0, 0}, back[3] = {0, 0, 0}, wf = 0.0, wb = 0.0;
      for (int dy = -reach; dy <= reach; dy++) {
        const int qy = y + dy;
        if (qy < 0 || qy >= height) continue;
        for (int dx = -reach; dx <= reach; dx++) {
          const int qx = x + dx;
          if (qx < 0 || qx >= width) continue;
          const size_t j = (size_t)qy * (size_t)width + (size_t)qx;
          const float zq = sort_depth(depth[j]);
          const float d = sqrtf((float)(dx * dx + dy * dy));
          if (zq < zp) {
            const float wt = disk_weight(norm, coc[j], d);
            for (int k = 0; k < 3; k++) front[k] += (double)wt * color[k][j];
            wf += wt;
          } else {
            const float wt = disk_weight(norm, zq > zp ? fminf(coc[j], rp) : coc[j], d);
            for (int k = 0; k < 3; k++) back[k] += (double)wt * color[k][j];
            wb += wt;
          }
        }
      }
      /* The centre tap is in the back layer with weight > 0, so wb > 0. */
      const double alpha = fmin(wf, 1.0);
      for (int k = 0; k < 3; k++) {
        const double b = back[k] / wb;
        out[k][i] = (float)(wf > 0.0 ? alpha * (front[k] / wf) + (1.0 - alpha) * b : b);
      }
    }
  return FV_OK;
}
