/* Image-quality metrics; the definitions are in metrics.h. */
#include "metrics.h"

#include <math.h>
#include <stdlib.h>

#define SSIM_SIGMA 1.5
#define SSIM_K1 0.01
#define SSIM_K2 0.03
#define SSIM_L 1.0

double fv_tonemap(double x) {
  if (isnan(x)) return x;
  if (x <= 0.0) return 0.0;
  if (isinf(x)) return 1.0; /* x / (1 + x) would be inf / inf */
  return pow(x / (1.0 + x), 1.0 / 2.2);
}

static fv_status check_pair(const fv_rgb_view *a, const fv_rgb_view *b, const char *what,
                            fv_error *err) {
  if (a->width <= 0 || a->height <= 0)
    return fv_fail(err, FV_ERR_SHAPE, "%s: empty image (%dx%d)", what, a->width, a->height);
  if (a->width != b->width || a->height != b->height)
    return fv_fail(err, FV_ERR_SHAPE, "%s: image sizes differ (%dx%d vs %dx%d)", what, a->width,
                   a->height, b->width, b->height);
  return FV_OK;
}

static size_t pixels(const fv_rgb_view *a) { return (size_t)a->width * (size_t)a->height; }

fv_status fv_metric_rmse(const fv_rgb_view *a, const fv_rgb_view *b, double *rmse, fv_error *err) {
  fv_status st = check_pair(a, b, "rmse", err);
  if (st) return st;
  const size_t n = pixels(a);
  double sum = 0.0;
  for (int k = 0; k < 3; k++)
    for (size_t i = 0; i < n; i++) {
      const double d = (double)a->c[k][i] - (double)b->c[k][i];
      sum += d * d;
    }
  *rmse = sqrt(sum / (3.0 * (double)n));
  return FV_OK;
}

fv_status fv_metric_psnr(const fv_rgb_view *a, const fv_rgb_view *b, double *psnr_db, fv_error *err) {
  fv_status st = check_pair(a, b, "psnr", err);
  if (st) return st;
  const size_t n = pixels(a);
  double sum = 0.0;
  for (int k = 0; k < 3; k++)
    for (size_t i = 0; i < n; i++) {
      const double d = fv_tonemap(a->c[k][i]) - fv_tonemap(b->c[k][i]);
      sum += d * d;
    }
  const double mse = sum / (3.0 * (double)n);
  /* log10(0) is -inf, so identical images give +inf without a special case;
   * a NaN MSE stays NaN. */
  *psnr_db = -10.0 * log10(mse);
  return FV_OK;
}

/* Horizontally filtered moments of one row, for the separable SSIM window. */
enum { M_X, M_Y, M_XX, M_YY, M_XY, M_COUNT };

static void ssim_row(const float *ra, const float *rb, int width, const double *g, double *ta,
                     double *tb, double *out /* M_COUNT * (width - 10) */) {
  const int ow = width - (FV_SSIM_WINDOW - 1);
  for (int x = 0; x < width; x++) {
    ta[x] = fv_tonemap(ra[x]);
    tb[x] = fv_tonemap(rb[x]);
  }
  for (int x = 0; x < ow; x++) {
    double m[M_COUNT] = {0};
    for (int i = 0; i < FV_SSIM_WINDOW; i++) {
      const double u = ta[x + i], v = tb[x + i];
      m[M_X] += g[i] * u;
      m[M_Y] += g[i] * v;
      m[M_XX] += g[i] * u * u;
      m[M_YY] += g[i] * v * v;
      m[M_XY] += g[i] * u * v;
    }
    for (int q = 0; q < M_COUNT; q++) out[(size_t)q * (size_t)ow + (size_t)x] = m[q];
  }
}

/* Mean SSIM of one channel.  The horizontal pass of each row is kept in a
 * ring of FV_SSIM_WINDOW rows, so memory is O(width), not O(image). */
static double ssim_channel(const float *a, const float *b, int width, int height, const double *g,
                           double *ring, double *ta, double *tb) {
  const int ow = width - (FV_SSIM_WINDOW - 1);
  const size_t row_size = (size_t)M_COUNT * (size_t)ow;
  const double c1 = (SSIM_K1 * SSIM_L) * (SSIM_K1 * SSIM_L);
  const double c2 = (SSIM_K2 * SSIM_L) * (SSIM_K2 * SSIM_L);
  double sum = 0.0;
  for (int r = 0; r < height; r++) {
    ssim_row(a + (size_t)r * (size_t)width, b + (size_t)r * (size_t)width, width, g, ta, tb,
             ring + (size_t)(r % FV_SSIM_WINDOW) * row_size);
    if (r < FV_SSIM_WINDOW - 1) continue;
    const int top = r - (FV_SSIM_WINDOW - 1);
    for (int x = 0; x < ow; x++) {
      double m[M_COUNT] = {0};
      for (int j = 0; j < FV_SSIM_WINDOW; j++) {
        const double *row = ring + (size_t)((top + j) % FV_SSIM_WINDOW) * row_size;
        for (int q = 0; q < M_COUNT; q++) m[q] += g[j] * row[(size_t)q * (size_t)ow + (size_t)x];
      }
      const double mx = m[M_X], my = m[M_Y];
      const double vx = m[M_XX] - mx * mx, vy = m[M_YY] - my * my, cxy = m[M_XY] - mx * my;
      sum += ((2.0 * mx * my + c1) * (2.0 * cxy + c2)) /
             ((mx * mx + my * my + c1) * (vx + vy + c2));
    }
  }
  return sum / ((double)ow * (double)(height - (FV_SSIM_WINDOW - 1)));
}

fv_status fv_metric_ssim(const fv_rgb_view *a, const fv_rgb_view *b, double *ssim, fv_error *err) {
  fv_status st = check_pair(a, b, "ssim", err);
  if (st) return st;
  if (a->width < FV_SSIM_WINDOW || a->height < FV_SSIM_WINDOW)
    return fv_fail(err, FV_ERR_SHAPE, "ssim: image %dx%d is smaller than the %dx%d window",
                   a->width, a->height, FV_SSIM_WINDOW, FV_SSIM_WINDOW);
  double g[FV_SSIM_WINDOW], gsum = 0.0;
  for (int i = 0; i < FV_SSIM_WINDOW; i++) {
    const double d = i - (FV_SSIM_WINDOW - 1) / 2;
    g[i] = exp(-d * d / (2.0 * SSIM_SIGMA * SSIM_SIGMA));
    gsum += g[i];
  }
  for (int i = 0; i < FV_SSIM_WINDOW; i++) g[i] /= gsum;

  const size_t ow = (size_t)a->width - (FV_SSIM_WINDOW - 1);
  double *ring = malloc(sizeof(double) * FV_SSIM_WINDOW * M_COUNT * ow);
  double *tone = malloc(sizeof(double) * 2 * (size_t)a->width);
  if (!ring || !tone) {
    free(ring);
    free(tone);
    return fv_fail(err, FV_ERR_NOMEM, "ssim: out of memory for a %d-pixel row", a->width);
  }
  double sum = 0.0;
  for (int k = 0; k < 3; k++)
    sum += ssim_channel(a->c[k], b->c[k], a->width, a->height, g, ring, tone,
                        tone + a->width);
  free(ring);
  free(tone);
  *ssim = sum / 3.0;
  return FV_OK;
}

fv_status fv_metric_temporal(const fv_rgb_view *out_prev, const fv_rgb_view *out,
                             const fv_rgb_view *ref_prev, const fv_rgb_view *ref,
                             double *l1, fv_error *err) {
  fv_status st = check_pair(out, out_prev, "temporal error (output frames)", err);
  if (!st) st = check_pair(out, ref, "temporal error (output vs reference)", err);
  if (!st) st = check_pair(out, ref_prev, "temporal error (reference frames)", err);
  if (st) return st;
  const size_t n = pixels(out);
  double sum = 0.0;
  for (int k = 0; k < 3; k++)
    for (size_t i = 0; i < n; i++) {
      const double dout = fv_tonemap(out->c[k][i]) - fv_tonemap(out_prev->c[k][i]);
      const double dref = fv_tonemap(ref->c[k][i]) - fv_tonemap(ref_prev->c[k][i]);
      sum += fabs(dout - dref);
    }
  *l1 = sum / (3.0 * (double)n);
  return FV_OK;
}
