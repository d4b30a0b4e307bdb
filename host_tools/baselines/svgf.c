/* SVGF without reprojection; what is implemented and why is in svgf.h. */
#include "svgf.h"

#include <math.h>
#include <stdint.h>
#include <string.h>

static const float b3[5] = {1.0f / 16, 1.0f / 4, 3.0f / 8, 1.0f / 4, 1.0f / 16};

/* SVGF caps the history so a long static shot still adapts (alpha wins). */
#define MAX_HISTORY 32.0f
/* Below this history length variance comes from the 7x7 spatial estimate. */
#define MIN_TEMPORAL_HISTORY 4.0f
#define VARIANCE_EPS 1e-10f

/* illum 3, moments 2, length 1, prev depth 1, prev normal 3, prev albedo 3 */
enum { STATE_PLANES = 13 };
/* raw illumination 3, ping 3, pong 3, variance ping 1, pong 1, 3x3 variance 1, slope 1 */
enum { SCRATCH_PLANES = 13 };

/* The paper's values except the three sigmas, tuned for mean PSNR on the
 * fixtures (docs/baselines.md); the static-camera tolerances are tight
 * because a slow camera move keeps most depths within 1%. */
void fv_svgf_defaults(fv_svgf_params *p) {
  p->alpha_color = 0.2f;
  p->alpha_moments = 0.2f;
  p->iterations = 5;
  p->sigma_luminance = 6.0f;
  p->sigma_normal = 8.0f;
  p->sigma_depth = 2.0f;
  p->static_depth_tol = 1e-3f;
  p->static_normal_cos = 0.99995f;
  p->static_albedo_tol = 0.02f;
  p->static_fraction = 0.5f;
}

static size_t planes_floats(int width, int height, size_t planes) {
  if (width <= 0 || height <= 0) return 0;
  const size_t n = (size_t)width * (size_t)height;
  if (n / (size_t)width != (size_t)height || n > SIZE_MAX / planes) return 0;
  return n * planes;
}

size_t fv_svgf_state_floats(int width, int height) {
  return planes_floats(width, height, STATE_PLANES);
}

size_t fv_svgf_scratch_floats(int width, int height) {
  return planes_floats(width, height, SCRATCH_PLANES);
}

fv_status fv_svgf_state_init(fv_svgf_state *s, int width, int height, float *block,
                             fv_error *err) {
  if (!fv_svgf_state_floats(width, height))
    return fv_fail(err, FV_ERR_ARG, "svgf: bad image size %dx%d", width, height);
  if (!block) return fv_fail(err, FV_ERR_ARG, "svgf: missing state buffer");
  const size_t n = (size_t)width * (size_t)height;
  memset(s, 0, sizeof *s);
  s->width = width;
  s->height = height;
  float *next = block;
  for (int k = 0; k < 3; k++, next += n) s->illum[k] = next;
  for (int k = 0; k < 2; k++, next += n) s->moments[k] = next;
  s->length = next;
  next += n;
  s->prev_depth = next;
  next += n;
  for (int k = 0; k < 3; k++, next += n) s->prev_normal[k] = next;
  for (int k = 0; k < 3; k++, next += n) s->prev_albedo[k] = next;
  return FV_OK;
}

static float luminance(float r, float g, float b) {
  return 0.2126f * r + 0.7152f * g + 0.0722f * b;
}

/* Did pixel i's G-buffer stay put since the previous frame?  NaN in either
 * fails every comparison and so counts as a change. */
static int pixel_consistent(const fv_gbuffer *g, const fv_svgf_state *s, const fv_svgf_params *p,
                            size_t i) {
  const float z = fv_guide_depth(g->depth[i]), zo = s->prev_depth[i];
  if (!(fabsf(z - zo) <= p->static_depth_tol * fminf(z, zo))) return 0;
  float dn2 = 0.0f;
  for (int k = 0; k < 3; k++) {
    const float d = g->normal[k][i] - s->prev_normal[k][i];
    dn2 += d * d;
  }
  /* For unit normals |n - n'|^2 = 2 - 2 cos(angle). */
  if (!(dn2 <= 2.0f * (1.0f - p->static_normal_cos))) return 0;
  for (int k = 0; k < 3; k++)
    if (!(fabsf(g->albedo[k][i] - s->prev_albedo[k][i]) <= p->static_albedo_tol)) return 0;
  return 1;
}

static int has_surface(const fv_gbuffer *g, size_t i) {
  const float x = g->normal[0][i], y = g->normal[1][i], z = g->normal[2][i];
  return x * x + y * y + z * z >= 0.25f;
}

static float normal_weight(const fv_gbuffer *g, size_t i, size_t j, float power) {
  float dot = 0.0f, lp = 0.0f, lq = 0.0f;
  for (int k = 0; k < 3; k++) {
    const float a = g->normal[k][i], b = g->normal[k][j];
    dot += a * b;
    lp += a * a;
    lq += b * b;
  }
  if (lp < 0.25f && lq < 0.25f) return 1.0f; /* both "no surface" */
  if (!(dot > 0.0f)) return 0.0f;
  return powf(fminf(dot, 1.0f), power); /* non-unit normals must not weigh > 1 */
}

/* Steps 2 and 3: the static test and temporal accumulation into integ. */
static void accumulate(const fv_gbuffer *g, const fv_svgf_params *p, fv_svgf_state *s,
                       float *const raw[3], float *const integ[3]) {
  const size_t n = (size_t)g->width * (size_t)g->height;
  int use_history = 0;
  if (s->frames > 0) {
    /* Background (zero normal, e.g. a uniform sky) looks the same from a
     * moving camera, so only surface pixels vote, unless there are none. */
    size_t consistent = 0, surface = 0, consistent_all = 0;
    for (size_t i = 0; i < n; i++) {
      const int ok = pixel_consistent(g, s, p, i);
      consistent_all += (size_t)ok;
      if (has_surface(g, i)) {
        surface++;
        consistent += (size_t)ok;
      }
    }
    if (!surface) consistent = consistent_all, surface = n;
    use_history = (double)consistent >= (double)p->static_fraction * (double)surface;
  }
  for (size_t i = 0; i < n; i++) {
    const int keep = use_history && pixel_consistent(g, s, p, i);
    const float len = keep ? fminf(s->length[i] + 1.0f, MAX_HISTORY) : 1.0f;
    const float ac = keep ? fmaxf(p->alpha_color, 1.0f / len) : 1.0f;
    const float am = keep ? fmaxf(p->alpha_moments, 1.0f / len) : 1.0f;
    for (int k = 0; k < 3; k++)
      integ[k][i] = (1.0f - ac) * (keep ? s->illum[k][i] : 0.0f) + ac * raw[k][i];
    const float l = luminance(raw[0][i], raw[1][i], raw[2][i]);
    s->moments[0][i] = (1.0f - am) * (keep ? s->moments[0][i] : 0.0f) + am * l;
    s->moments[1][i] = (1.0f - am) * (keep ? s->moments[1][i] : 0.0f) + am * l * l;
    s->length[i] = len;
  }
  s->camera_static = use_history;
  s->frames = use_history ? s->frames + 1 : 1;
}

static void save_gbuffer(const fv_gbuffer *g, fv_svgf_state *s) {
  const size_t n = (size_t)g->width * (size_t)g->height;
  for (size_t i = 0; i < n; i++) s->prev_depth[i] = fv_guide_depth(g->depth[i]);
  for (int k = 0; k < 3; k++) {
    memcpy(s->prev_normal[k], g->normal[k], n * sizeof(float));
    memcpy(s->prev_albedo[k], g->albedo[k], n * sizeof(float));
  }
}

/* Step 4.  The subtraction is done in double: mu2 and mu1^2 are close for
 * low-noise pixels and float would leave mostly round-off. */
static void estimate_variance(const fv_gbuffer *g, const fv_svgf_params *p,
                              const fv_svgf_state *s, const float *grad, float *var) {
  const int w = g->width, h = g->height;
  for (int y = 0; y < h; y++)
    for (int x = 0; x < w; x++) {
      const size_t i = (size_t)y * (size_t)w + (size_t)x;
      const float len = s->length[i];
      if (len >= MIN_TEMPORAL_HISTORY) {
        const double m1 = s->moments[0][i];
        var[i] = (float)fmax(0.0, (double)s->moments[1][i] - m1 * m1);
        continue;
      }
      const float zp = fv_guide_depth(g->depth[i]);
      double m1 = 0.0, m2 = 0.0, wsum = 0.0;
      for (int dy = -3; dy <= 3; dy++) {
        const int qy = y + dy;
        if (qy < 0 || qy >= h) continue;
        for (int dx = -3; dx <= 3; dx++) {
          const int qx = x + dx;
          if (qx < 0 || qx >= w) continue;
          const size_t j = (size_t)qy * (size_t)w + (size_t)qx;
          float wt = 1.0f;
          if (dx || dy)
            wt = fv_depth_weight(zp, grad[i], fv_guide_depth(g->depth[j]),
                                 sqrtf((float)(dx * dx + dy * dy)), p->sigma_depth) *
                 normal_weight(g, i, j, p->sigma_normal);
          m1 += wt * s->moments[0][j];
          m2 += wt * s->moments[1][j];
          wsum += wt;
        }
      }
      m1 /= wsum;
      m2 /= wsum;
      var[i] = (float)(fmax(0.0, m2 - m1 * m1) * (MIN_TEMPORAL_HISTORY / len));
    }
}

/* The 3x3 Gaussian (1/4, 1/2, 1/4)^2 of the variance that steers w_l; it
 * keeps a single lucky low-variance pixel from stopping the filter. */
static void blur_variance(int w, int h, const float *var, float *out) {
  static const float k3[3] = {0.25f, 0.5f, 0.25f};
  for (int y = 0; y < h; y++)
    for (int x = 0; x < w; x++) {
      float sum = 0.0f, wsum = 0.0f;
      for (int dy = -1; dy <= 1; dy++) {
        const int qy = y + dy;
        if (qy < 0 || qy >= h) continue;
        for (int dx = -1; dx <= 1; dx++) {
          const int qx = x + dx;
          if (qx < 0 || qx >= w) continue;
          const float wt = k3[dx + 1] * k3[dy + 1];
          sum += wt * var[(size_t)qy * (size_t)w + (size_t)qx];
          wsum += wt;
        }
      }
      out[(size_t)y * (size_t)w + (size_t)x] = sum / wsum;
    }
}

/* Step 5: one variance-guided à-trous pass, taps `step` apart. */
static void svgf_pass(const fv_gbuffer *g, const fv_svgf_params *p, const float *grad, int step,
                      const float *const src[3], const float *var, const float *gvar,
                      float *const dst[3], float *var_out) {
  const int w = g->width, h = g->height;
  for (int y = 0; y < h; y++)
    for (int x = 0; x < w; x++) {
      const size_t i = (size_t)y * (size_t)w + (size_t)x;
      const float lp = luminance(src[0][i], src[1][i], src[2][i]);
      const float inv_phi = 1.0f / (p->sigma_luminance * sqrtf(gvar[i] + VARIANCE_EPS));
      const float zp = fv_guide_depth(g->depth[i]);
      float sum[3] = {0, 0, 0}, wsum = 0.0f, vsum = 0.0f;
      for (int dy = -2; dy <= 2; dy++) {
        const int qy = y + dy * step;
        if (qy < 0 || qy >= h) continue;
        for (int dx = -2; dx <= 2; dx++) {
          const int qx = x + dx * step;
          if (qx < 0 || qx >= w) continue;
          const size_t j = (size_t)qy * (size_t)w + (size_t)qx;
          float wt = b3[dx + 2] * b3[dy + 2];
          if (dx || dy) {
            const float lq = luminance(src[0][j], src[1][j], src[2][j]);
            const float dist = (float)step * sqrtf((float)(dx * dx + dy * dy));
            wt *= expf(-fabsf(lp - lq) * inv_phi) *
                  fv_depth_weight(zp, grad[i], fv_guide_depth(g->depth[j]), dist,
                                  p->sigma_depth) *
                  normal_weight(g, i, j, p->sigma_normal);
          }
          for (int k = 0; k < 3; k++) sum[k] += wt * src[k][j];
          wsum += wt;
          vsum += wt * wt * var[j];
        }
      }
      for (int k = 0; k < 3; k++) dst[k][i] = sum[k] / wsum;
      var_out[i] = vsum / (wsum * wsum);
    }
}

static fv_status check_params(const fv_svgf_params *p, fv_error *err) {
  if (p->iterations < 1 || p->iterations > 10)
    return fv_fail(err, FV_ERR_ARG, "svgf: iterations %d out of range 1..10", p->iterations);
  if (!(p->alpha_color > 0 && p->alpha_color <= 1) ||
      !(p->alpha_moments > 0 && p->alpha_moments <= 1))
    return fv_fail(err, FV_ERR_ARG, "svgf: alphas %g, %g must be in (0, 1]", p->alpha_color,
                   p->alpha_moments);
  if (!(p->sigma_luminance > 0) || !(p->sigma_normal >= 0) || !(p->sigma_depth > 0))
    return fv_fail(err, FV_ERR_ARG, "svgf: sigmas %g %g %g must be positive",
                   p->sigma_luminance, p->sigma_normal, p->sigma_depth);
  if (!(p->static_depth_tol >= 0) || !(p->static_albedo_tol >= 0) ||
      !(p->static_normal_cos <= 1) || !(p->static_fraction >= 0 && p->static_fraction <= 1))
    return fv_fail(err, FV_ERR_ARG, "svgf: bad static-camera tolerances");
  return FV_OK;
}

fv_status fv_svgf(const fv_gbuffer *g, const fv_svgf_params *p, fv_svgf_state *s, float *scratch,
                  float *const out[3], fv_error *err) {
  fv_status st = fv_gbuffer_check(g, "svgf", err);
  if (!st) st = check_params(p, err);
  if (st) return st;
  if (g->width != s->width || g->height != s->height)
    return fv_fail(err, FV_ERR_SHAPE, "svgf: frame is %dx%d but the history is %dx%d", g->width,
                   g->height, s->width, s->height);
  if (!scratch || !out[0] || !out[1] || !out[2])
    return fv_fail(err, FV_ERR_ARG, "svgf: missing scratch or output buffer");
  const size_t n = (size_t)g->width * (size_t)g->height;
  float *raw[3] = {scratch, scratch + n, scratch + 2 * n};
  float *a[3] = {scratch + 3 * n, scratch + 4 * n, scratch + 5 * n};
  float *b[3] = {scratch + 6 * n, scratch + 7 * n, scratch + 8 * n};
  float *var_a = scratch + 9 * n, *var_b = scratch + 10 * n, *gvar = scratch + 11 * n;
  float *grad = scratch + 12 * n;

  fv_demodulate(g, raw);
  fv_depth_slope(g, grad);
  accumulate(g, p, s, raw, a);
  save_gbuffer(g, s);
  estimate_variance(g, p, s, grad, var_a);
  for (int it = 0; it < p->iterations; it++) {
    blur_variance(g->width, g->height, var_a, gvar);
    const float *const src[3] = {a[0], a[1], a[2]};
    svgf_pass(g, p, grad, 1 << it, src, var_a, gvar, b, var_b);
    for (int k = 0; k < 3; k++) {
      float *t = a[k];
      a[k] = b[k];
      b[k] = t;
    }
    float *t = var_a;
    var_a = var_b;
    var_b = t;
    if (it == 0)
      for (int k = 0; k < 3; k++) memcpy(s->illum[k], a[k], n * sizeof(float));
  }
  const float *const res[3] = {a[0], a[1], a[2]};
  fv_remodulate(g, res, out);
  return FV_OK;
}
