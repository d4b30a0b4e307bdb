/* Edge-avoiding à-trous wavelet denoiser; what and why is in atrous.h. */
#include "atrous.h"

#include <math.h>
#include <stdint.h>
#include <string.h>

/* B3-spline taps (1/16, 1/4, 3/8, 1/4, 1/16). */
static const float b3[5] = {1.0f / 16, 1.0f / 4, 3.0f / 8, 1.0f / 4, 1.0f / 16};

/* Planes of scratch: two illumination ping-pong buffers and the depth slope. */
enum { ATROUS_PLANES = 3 + 3 + 1 };

/* Tuned for mean PSNR on the fixtures (docs/baselines.md).  The colour term
 * is nearly off in the first passes: on 1 spp input a tighter one stops at
 * every firefly and leaves it as a speckle. */
void fv_atrous_defaults(fv_atrous_params *p) {
  p->iterations = 5;
  p->sigma_color = 128.0f;
  p->sigma_normal = 0.5f;
  p->sigma_depth = 1.0f;
}

size_t fv_atrous_scratch_floats(int width, int height) {
  if (width <= 0 || height <= 0) return 0;
  const size_t n = (size_t)width * (size_t)height;
  if (n / (size_t)width != (size_t)height || n > SIZE_MAX / ATROUS_PLANES) return 0;
  return n * ATROUS_PLANES;
}

float fv_guide_depth(float z) { return (isfinite(z) && z > 0.0f) ? z : FV_DEPTH_FAR; }

fv_status fv_gbuffer_check(const fv_gbuffer *g, const char *who, fv_error *err) {
  if (g->width <= 0 || g->height <= 0 || (size_t)g->width > SIZE_MAX / (size_t)g->height)
    return fv_fail(err, FV_ERR_ARG, "%s: bad image size %dx%d", who, g->width, g->height);
  for (int k = 0; k < 3; k++)
    if (!g->color[k] || !g->albedo[k] || !g->normal[k])
      return fv_fail(err, FV_ERR_ARG, "%s: missing color, albedo or normal plane", who);
  if (!g->depth) return fv_fail(err, FV_ERR_ARG, "%s: missing depth plane", who);
  return FV_OK;
}

void fv_demodulate(const fv_gbuffer *g, float *const illum[3]) {
  const size_t n = (size_t)g->width * (size_t)g->height;
  for (int k = 0; k < 3; k++)
    for (size_t i = 0; i < n; i++) {
      const float a = g->albedo[k][i], c = g->color[k][i];
      /* Negative or NaN albedo would flip or poison the division; treat it
       * as black, which makes the division a no-op scale by 1/eps. */
      const float ac = (isfinite(a) && a > 0.0f) ? a : 0.0f;
      const float v = c / (ac + FV_ALBEDO_EPS);
      illum[k][i] = isfinite(v) ? v : 0.0f;
    }
}

void fv_remodulate(const fv_gbuffer *g, const float *const illum[3], float *const out[3]) {
  const size_t n = (size_t)g->width * (size_t)g->height;
  for (int k = 0; k < 3; k++)
    for (size_t i = 0; i < n; i++) {
      const float a = g->albedo[k][i];
      const float ac = (isfinite(a) && a > 0.0f) ? a : 0.0f;
      out[k][i] = illum[k][i] * (ac + FV_ALBEDO_EPS);
    }
}

/* The smaller one-sided difference, so a silhouette pixel keeps its own
 * surface's slope instead of the depth jump next to it. */
static float one_sided(float left, float centre, float right, int has_left, int has_right) {
  const float b = has_left ? fabsf(centre - left) : INFINITY;
  const float f = has_right ? fabsf(right - centre) : INFINITY;
  const float d = fminf(b, f);
  return isfinite(d) ? d : 0.0f; /* a 1-pixel-wide image has no slope */
}

void fv_depth_slope(const fv_gbuffer *g, float *grad) {
  const int w = g->width, h = g->height;
  for (int y = 0; y < h; y++)
    for (int x = 0; x < w; x++) {
      const size_t i = (size_t)y * (size_t)w + (size_t)x;
      const float z = fv_guide_depth(g->depth[i]);
      const float zl = x > 0 ? fv_guide_depth(g->depth[i - 1]) : z;
      const float zr = x + 1 < w ? fv_guide_depth(g->depth[i + 1]) : z;
      const float zu = y > 0 ? fv_guide_depth(g->depth[i - (size_t)w]) : z;
      const float zd = y + 1 < h ? fv_guide_depth(g->depth[i + (size_t)w]) : z;
      grad[i] = one_sided(zl, z, zr, x > 0, x + 1 < w) + one_sided(zu, z, zd, y > 0, y + 1 < h);
    }
}

float fv_depth_weight(float zp, float gp, float zq, float dist, float sigma) {
  const float denom = dist * (sigma * gp + 1e-4f * zp);
  /* Both FV_DEPTH_FAR: the same "no surface", not a silhouette. */
  const float dz = fabsf(zp - zq);
  if (dz == 0.0f) return 1.0f;
  return expf(-dz / denom);
}

/* One à-trous pass with taps `step` pixels apart, src -> dst. */
static void atrous_pass(const fv_gbuffer *g, const fv_atrous_params *p, const float *grad,
                        float inv_sc2, int step, const float *const src[3],
                        float *const dst[3]) {
  const int w = g->width, h = g->height;
  const float inv_sn2 = 1.0f / (p->sigma_normal * p->sigma_normal);
  for (int y = 0; y < h; y++)
    for (int x = 0; x < w; x++) {
      const size_t i = (size_t)y * (size_t)w + (size_t)x;
      const float cp[3] = {src[0][i], src[1][i], src[2][i]};
      const float np[3] = {g->normal[0][i], g->normal[1][i], g->normal[2][i]};
      const float zp = fv_guide_depth(g->depth[i]), gp = grad[i];
      float sum[3] = {0, 0, 0}, wsum = 0.0f;
      for (int dy = -2; dy <= 2; dy++) {
        const int qy = y + dy * step;
        if (qy < 0 || qy >= h) continue;
        for (int dx = -2; dx <= 2; dx++) {
          const int qx = x + dx * step;
          if (qx < 0 || qx >= w) continue;
          const size_t j = (size_t)qy * (size_t)w + (size_t)qx;
          float dc2 = 0.0f, dn2 = 0.0f;
          for (int k = 0; k < 3; k++) {
            const float dc = src[k][j] - cp[k], dn = g->normal[k][j] - np[k];
            dc2 += dc * dc;
            dn2 += dn * dn;
          }
          const float dist = (float)step * sqrtf((float)(dx * dx + dy * dy));
          const float wz = (dx || dy) ? fv_depth_weight(zp, gp, fv_guide_depth(g->depth[j]), dist,
                                                        p->sigma_depth)
                                      : 1.0f;
          const float wt = b3[dx + 2] * b3[dy + 2] * expf(-dc2 * inv_sc2 - dn2 * inv_sn2) * wz;
          for (int k = 0; k < 3; k++) sum[k] += wt * src[k][j];
          wsum += wt;
        }
      }
      for (int k = 0; k < 3; k++) dst[k][i] = sum[k] / wsum;
    }
}

static float mean_luminance(float *const c[3], size_t n) {
  double s = 0.0;
  for (size_t i = 0; i < n; i++) s += 0.2126 * c[0][i] + 0.7152 * c[1][i] + 0.0722 * c[2][i];
  return (float)(s / (double)n);
}

fv_status fv_atrous(const fv_gbuffer *g, const fv_atrous_params *p, float *scratch,
                    float *const out[3], fv_error *err) {
  fv_status st = fv_gbuffer_check(g, "atrous", err);
  if (st) return st;
  if (p->iterations < 1 || p->iterations > 10 || !(p->sigma_color > 0) ||
      !(p->sigma_normal > 0) || !(p->sigma_depth > 0))
    return fv_fail(err, FV_ERR_ARG,
                   "atrous: bad parameters (iterations %d, sigmas %g %g %g; need 1..10 and > 0)",
                   p->iterations, p->sigma_color, p->sigma_normal, p->sigma_depth);
  if (!scratch || !out[0] || !out[1] || !out[2])
    return fv_fail(err, FV_ERR_ARG, "atrous: missing scratch or output buffer");
  const size_t n = (size_t)g->width * (size_t)g->height;
  float *a[3] = {scratch, scratch + n, scratch + 2 * n};
  float *b[3] = {scratch + 3 * n, scratch + 4 * n, scratch + 5 * n};
  float *grad = scratch + 6 * n;

  fv_demodulate(g, a);
  fv_depth_slope(g, grad);
  /* The tiny floor keeps a black frame from dividing by zero. */
  const float lbar = fmaxf(mean_luminance(a, n), 1e-6f);
  float sc = p->sigma_color * lbar;
  for (int it = 0; it < p->iterations; it++) {
    const float *const src[3] = {a[0], a[1], a[2]};
    atrous_pass(g, p, grad, 1.0f / (sc * sc), 1 << it, src, b);
    for (int k = 0; k < 3; k++) {
      float *t = a[k];
      a[k] = b[k];
      b[k] = t;
    }
    sc *= 0.5f;
  }
  const float *const res[3] = {a[0], a[1], a[2]};
  fv_remodulate(g, res, out);
  return FV_OK;
}
