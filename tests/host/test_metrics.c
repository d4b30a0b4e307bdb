/* host_tools/metrics.c against an independent float64 numpy/scipy computation
 * (tests/host/metrics_ref.py, run with Debian's /usr/bin/python3) on random
 * HDR images, plus cases whose answer is known in closed form. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmocka.h>

#include "../../host_tools/io/exr.h"
#include "../../host_tools/metrics.h"

/* Owned planar RGB image for the tests. */
typedef struct img {
  int w, h;
  float *p; /* 3 * w * h */
} img;

static img img_new(int w, int h) {
  img m = {w, h, calloc((size_t)3 * (size_t)w * (size_t)h, sizeof(float))};
  assert_non_null(m.p);
  return m;
}

static fv_rgb_view view(const img *m) {
  const size_t n = (size_t)m->w * (size_t)m->h;
  fv_rgb_view v = {m->w, m->h, {m->p, m->p + n, m->p + 2 * n}};
  return v;
}

static void img_fill(img *m, float value) {
  for (size_t i = 0; i < (size_t)3 * (size_t)m->w * (size_t)m->h; i++) m->p[i] = value;
}

/* xorshift64*: deterministic across libcs, unlike rand(). */
static uint64_t rng_state = 0x9E3779B97F4A7C15ull;
static double rng_uniform(void) {
  rng_state ^= rng_state >> 12;
  rng_state ^= rng_state << 25;
  rng_state ^= rng_state >> 27;
  return (double)((rng_state * 2685821657736338717ull) >> 11) * (1.0 / 9007199254740992.0);
}

/* HDR-like values: mostly in [0, 2], some bright outliers, some negatives and
 * exact zeros, so every branch of the tone map is exercised. */
static void img_random_hdr(img *m) {
  for (size_t i = 0; i < (size_t)3 * (size_t)m->w * (size_t)m->h; i++) {
    const double u = rng_uniform();
    if (u < 0.02) m->p[i] = 0.0f;
    else if (u < 0.04) m->p[i] = (float)(-0.5 * rng_uniform());
    else if (u < 0.07) m->p[i] = (float)(5.0 + 95.0 * rng_uniform());
    else m->p[i] = (float)(2.0 * rng_uniform());
  }
}

/* b = a plus noise, so SSIM and PSNR land in a realistic middle range. */
static void img_noisy_copy(const img *a, img *b, double amount) {
  for (size_t i = 0; i < (size_t)3 * (size_t)a->w * (size_t)a->h; i++)
    b->p[i] = a->p[i] + (float)(amount * (rng_uniform() - 0.5));
}

static char tmpdir[] = "/tmp/fv_test_metrics_XXXXXX";

static int setup_dir(void **state) {
  (void)state;
  return mkdtemp(tmpdir) ? 0 : -1;
}

static int teardown_dir(void **state) {
  (void)state;
  char cmd[256];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", tmpdir);
  return system(cmd) == 0 ? 0 : -1;
}

static void write_raw(const img *m, const char *name, char *path, size_t path_size) {
  snprintf(path, path_size, "%s/%s", tmpdir, name);
  FILE *f = fopen(path, "wb");
  assert_non_null(f);
  const size_t n = (size_t)3 * (size_t)m->w * (size_t)m->h;
  assert_int_equal(fwrite(m->p, sizeof(float), n, f), n);
  assert_int_equal(fclose(f), 0);
}

/* The directory of this source file, where metrics_ref.py lives.  make and
 * tests/run.sh both run from the repository root, where __FILE__ resolves. */
static void ref_script(char *path, size_t size) {
  const char *slash = strrchr(__FILE__, '/');
  const int dir_len = slash ? (int)(slash - __FILE__) : 1;
  snprintf(path, size, "%.*s/metrics_ref.py", dir_len, slash ? __FILE__ : ".");
  if (access(path, R_OK) != 0) fail_msg("cannot find the reference script %s", path);
}

/* Runs the numpy reference on a (and b, and optionally the previous frames);
 * returns the number of values it printed. */
static int numpy_metrics(const img *a, const img *b, const img *a_prev, const img *b_prev,
                         double vals[4]) {
  char script[1024], pa[512], pb[512], pap[512] = "", pbp[512] = "", cmd[4096];
  ref_script(script, sizeof script);
  write_raw(a, "a.raw", pa, sizeof pa);
  write_raw(b, "b.raw", pb, sizeof pb);
  if (a_prev) {
    write_raw(a_prev, "ap.raw", pap, sizeof pap);
    write_raw(b_prev, "bp.raw", pbp, sizeof pbp);
  }
  snprintf(cmd, sizeof cmd, "/usr/bin/python3 '%s' %d %d '%s' '%s' %s %s", script, a->w, a->h, pa,
           pb, pap, pbp);
  FILE *p = popen(cmd, "r");
  assert_non_null(p);
  int n = 0;
  char tok[64];
  while (n < 4 && fscanf(p, "%63s", tok) == 1) vals[n++] = strtod(tok, NULL);
  const int rc = pclose(p);
  if (rc != 0) fail_msg("reference script failed (status %d): %s", rc, cmd);
  return n;
}

static void assert_close(double got, double want, double tol, const char *what) {
  if (!(fabs(got - want) <= tol))
    fail_msg("%s: got %.17g, numpy %.17g (|diff| %.3g > %.3g)", what, got, want,
             fabs(got - want), tol);
}

static void compare_with_numpy(int w, int h, double noise) {
  img a = img_new(w, h), b = img_new(w, h), ap = img_new(w, h), bp = img_new(w, h);
  img_random_hdr(&a);
  img_noisy_copy(&a, &b, noise);
  img_random_hdr(&ap);
  img_noisy_copy(&ap, &bp, noise);
  const fv_rgb_view va = view(&a), vb = view(&b), vap = view(&ap), vbp = view(&bp);
  double rmse, psnr, ssim, temporal, ref[4];
  fv_error err = {0};
  assert_int_equal(fv_metric_rmse(&va, &vb, &rmse, &err), FV_OK);
  assert_int_equal(fv_metric_psnr(&va, &vb, &psnr, &err), FV_OK);
  assert_int_equal(fv_metric_ssim(&va, &vb, &ssim, &err), FV_OK);
  assert_int_equal(fv_metric_temporal(&vap, &va, &vbp, &vb, &temporal, &err), FV_OK);
  assert_int_equal(numpy_metrics(&a, &b, &ap, &bp, ref), 4);
  /* Both sides work in double on the same float32 inputs; only summation
   * order differs, so agreement is near double precision. */
  assert_close(rmse, ref[0], 1e-12 * ref[0], "rmse");
  assert_close(psnr, ref[1], 1e-10, "psnr");
  assert_close(ssim, ref[2], 1e-11, "ssim");
  assert_close(temporal, ref[3], 1e-12, "temporal");
  /* A real comparison, not two NaNs or a trivially perfect score. */
  assert_true(ssim > 0.05 && ssim < 1.0 - 1e-9);
  assert_true(psnr > 5.0 && psnr < 80.0);
  free(a.p);
  free(b.p);
  free(ap.p);
  free(bp.p);
}

static void test_random_matches_numpy_small(void **state) {
  (void)state;
  compare_with_numpy(11, 11, 0.3); /* exactly one SSIM window */
  compare_with_numpy(12, 17, 0.1);
}

static void test_random_matches_numpy_odd(void **state) {
  (void)state;
  compare_with_numpy(37, 23, 0.2);
  compare_with_numpy(64, 48, 0.05);
}

/* Low noise pushes SSIM close to 1, where cancellation in var = E[x^2] - mu^2
 * would show up first. */
static void test_random_matches_numpy_high_ssim(void **state) {
  (void)state;
  compare_with_numpy(40, 31, 0.002);
}

static void test_identical_images(void **state) {
  (void)state;
  img a = img_new(20, 15);
  img_random_hdr(&a);
  const fv_rgb_view v = view(&a);
  double rmse, psnr, ssim, temporal;
  assert_int_equal(fv_metric_rmse(&v, &v, &rmse, NULL), FV_OK);
  assert_int_equal(fv_metric_psnr(&v, &v, &psnr, NULL), FV_OK);
  assert_int_equal(fv_metric_ssim(&v, &v, &ssim, NULL), FV_OK);
  assert_int_equal(fv_metric_temporal(&v, &v, &v, &v, &temporal, NULL), FV_OK);
  assert_true(rmse == 0.0);
  assert_true(isinf(psnr) && psnr > 0);
  assert_true(fabs(ssim - 1.0) < 1e-15);
  assert_true(temporal == 0.0);
  free(a.p);
}

static void test_constant_offset_closed_form(void **state) {
  (void)state;
  img a = img_new(16, 16), b = img_new(16, 16);
  img_fill(&a, 1.0f);
  img_fill(&b, 3.0f);
  const fv_rgb_view va = view(&a), vb = view(&b);
  double rmse, psnr, ssim;
  assert_int_equal(fv_metric_rmse(&va, &vb, &rmse, NULL), FV_OK);
  assert_int_equal(fv_metric_psnr(&va, &vb, &psnr, NULL), FV_OK);
  assert_int_equal(fv_metric_ssim(&va, &vb, &ssim, NULL), FV_OK);
  assert_true(fabs(rmse - 2.0) < 1e-15);
  const double ta = pow(0.5, 1 / 2.2), tb = pow(0.75, 1 / 2.2);
  assert_true(fabs(psnr - (-20.0 * log10(tb - ta))) < 1e-12);
  /* Flat images: only the luminance term of SSIM is left. */
  const double c1 = 0.01 * 0.01;
  assert_true(fabs(ssim - (2 * ta * tb + c1) / (ta * ta + tb * tb + c1)) < 1e-12);
  free(a.p);
  free(b.p);
}

static void test_tonemap(void **state) {
  (void)state;
  assert_true(fv_tonemap(0.0) == 0.0);
  assert_true(fv_tonemap(-3.0) == 0.0);
  assert_true(fv_tonemap(-1.0) == 0.0); /* would divide by zero without the clamp */
  assert_true(fv_tonemap(INFINITY) == 1.0);
  assert_true(fabs(fv_tonemap(1.0) - pow(0.5, 1 / 2.2)) < 1e-15);
  assert_true(isnan(fv_tonemap(NAN)));
  assert_true(fv_tonemap(1e30) <= 1.0);
}

static void test_nan_propagates(void **state) {
  (void)state;
  img a = img_new(12, 12), b = img_new(12, 12);
  img_fill(&a, 0.5f);
  img_fill(&b, 0.5f);
  a.p[40] = NAN;
  const fv_rgb_view va = view(&a), vb = view(&b);
  double rmse, psnr, ssim, temporal;
  assert_int_equal(fv_metric_rmse(&va, &vb, &rmse, NULL), FV_OK);
  assert_int_equal(fv_metric_psnr(&va, &vb, &psnr, NULL), FV_OK);
  assert_int_equal(fv_metric_ssim(&va, &vb, &ssim, NULL), FV_OK);
  assert_int_equal(fv_metric_temporal(&vb, &va, &vb, &vb, &temporal, NULL), FV_OK);
  assert_true(isnan(rmse) && isnan(psnr) && isnan(ssim) && isnan(temporal));
  free(a.p);
  free(b.p);
}

/* Output flickers by a fixed step while the reference is static: the error is
 * exactly that step in display space. */
static void test_temporal_flicker(void **state) {
  (void)state;
  img o0 = img_new(8, 8), o1 = img_new(8, 8), r = img_new(8, 8);
  img_fill(&o0, 0.5f);
  img_fill(&o1, 0.7f);
  img_fill(&r, 0.6f);
  const fv_rgb_view v0 = view(&o0), v1 = view(&o1), vr = view(&r);
  double l1;
  assert_int_equal(fv_metric_temporal(&v0, &v1, &vr, &vr, &l1, NULL), FV_OK);
  assert_true(fabs(l1 - (fv_tonemap(0.7f) - fv_tonemap(0.5f))) < 1e-15);
  /* The same change in the reference is not flicker. */
  assert_int_equal(fv_metric_temporal(&v0, &v1, &v0, &v1, &l1, NULL), FV_OK);
  assert_true(l1 == 0.0);
  free(o0.p);
  free(o1.p);
  free(r.p);
}

static void test_shape_errors(void **state) {
  (void)state;
  img a = img_new(12, 12), b = img_new(12, 13), s = img_new(10, 30);
  const fv_rgb_view va = view(&a), vb = view(&b), vs = view(&s);
  fv_error err = {0};
  double v;
  assert_int_equal(fv_metric_rmse(&va, &vb, &v, &err), FV_ERR_SHAPE);
  assert_non_null(strstr(err.msg, "12x12 vs 12x13"));
  assert_int_equal(fv_metric_psnr(&va, &vb, &v, &err), FV_ERR_SHAPE);
  assert_int_equal(fv_metric_ssim(&va, &vb, &v, &err), FV_ERR_SHAPE);
  assert_int_equal(fv_metric_temporal(&va, &va, &va, &vb, &v, &err), FV_ERR_SHAPE);
  assert_int_equal(fv_metric_ssim(&vs, &vs, &v, &err), FV_ERR_SHAPE);
  assert_non_null(strstr(err.msg, "smaller than the 11x11 window"));
  fv_rgb_view empty = va;
  empty.width = 0;
  assert_int_equal(fv_metric_rmse(&empty, &empty, &v, &err), FV_ERR_SHAPE);
  free(a.p);
  free(b.p);
  free(s.p);
}


/* --- fovea compare, end to end through the binary ------------------------- */

/* Runs `fovea ARGS` (tests/run.sh exports FOVEA_BIN; make builds it first),
 * stdout and stderr together; returns the exit status. */
static int run_fovea(const char *args, char *out, size_t size) {
  const char *bin = getenv("FOVEA_BIN");
  char cmd[4096];
  snprintf(cmd, sizeof cmd, "'%s' %s 2>&1", bin ? bin : "build/host/fovea", args);
  FILE *p = popen(cmd, "r");
  assert_non_null(p);
  const size_t n = fread(out, 1, size - 1, p);
  out[n] = '\0';
  const int st = pclose(p);
  return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

static void write_pair(const char *path, const img *color, const img *ref) {
  const size_t n = (size_t)color->w * (size_t)color->h;
  const char *names[6] = {"color.R", "color.G", "color.B", "reference.R", "reference.G",
                          "reference.B"};
  const float *rp = ref ? ref->p : NULL;
  const float *planes[6] = {color->p, color->p + n,      color->p + 2 * n,
                            rp,       rp ? rp + n : NULL, rp ? rp + 2 * n : NULL};
  fv_error err = {0};
  if (fv_exr_write(path, color->w, color->h, ref ? 6 : 3, names, planes, NULL, &err))
    fail_msg("%s", err.msg);
}

enum { SEQ = 3 };

static void test_cli_compare_csv(void **state) {
  (void)state;
  img o[SEQ], r[SEQ];
  char path[512], args[2048], out[16384];
  for (int f = 0; f < SEQ; f++) {
    o[f] = img_new(24, 16);
    r[f] = img_new(24, 16);
    img_random_hdr(&r[f]);
    img_noisy_copy(&r[f], &o[f], 0.2);
    snprintf(path, sizeof path, "%s/frame_%d.exr", tmpdir, f);
    write_pair(path, &o[f], &r[f]);
  }
  snprintf(args, sizeof args,
           "compare --frames '%s/frame_*.exr' --reference '%s/frame_*.exr' --csv '%s/m.csv'",
           tmpdir, tmpdir, tmpdir);
  assert_int_equal(run_fovea(args, out, sizeof out), 0);
  assert_non_null(strstr(out, "mean (3 frames)"));
  snprintf(path, sizeof path, "%s/m.csv", tmpdir);
  FILE *f = fopen(path, "r");
  assert_non_null(f);
  char line[4096];
  assert_non_null(fgets(line, sizeof line, f));
  assert_string_equal(line, "frame,reference,rmse,psnr_db,ssim,temporal_l1\n");
  double sum[4] = {0};
  for (int k = 0; k <= SEQ; k++) {
    assert_non_null(fgets(line, sizeof line, f));
    char *field[6], *p = line;
    for (int c = 0; c < 6; c++) {
      field[c] = p;
      p = strchr(p, ',');
      if (p) *p++ = '\0';
      else if (c < 5) fail_msg("short CSV line %d", k);
    }
    double want[4];
    if (k < SEQ) {
      const fv_rgb_view vo = view(&o[k]), vr = view(&r[k]);
      assert_int_equal(fv_metric_rmse(&vo, &vr, &want[0], NULL), FV_OK);
      assert_int_equal(fv_metric_psnr(&vo, &vr, &want[1], NULL), FV_OK);
      assert_int_equal(fv_metric_ssim(&vo, &vr, &want[2], NULL), FV_OK);
      want[3] = NAN;
      if (k > 0) {
        const fv_rgb_view vop = view(&o[k - 1]), vrp = view(&r[k - 1]);
        assert_int_equal(fv_metric_temporal(&vop, &vo, &vrp, &vr, &want[3], NULL), FV_OK);
      }
      for (int m = 0; m < 3; m++) sum[m] += want[m] / SEQ;
      if (k > 0) sum[3] += want[3] / (SEQ - 1);
      assert_non_null(strstr(field[0], "frame_"));
    } else {
      assert_string_equal(field[0], "mean");
      memcpy(want, sum, sizeof want);
    }
    for (int m = 0; m < 4; m++) {
      if (isnan(want[m])) {
        assert_string_equal(field[2 + m], "\n"); /* no temporal error for frame 0 */
        continue;
      }
      const double got = strtod(field[2 + m], NULL);
      assert_close(got, want[m], 1e-8 * fabs(want[m]), field[0]);
    }
  }
  assert_null(fgets(line, sizeof line, f));
  fclose(f);
  for (int k = 0; k < SEQ; k++) {
    free(o[k].p);
    free(r[k].p);
  }
}

/* A frame compared with itself: PSNR inf per frame and in the mean, in the
 * table and in the CSV; SSIM exactly 1. */
static void test_cli_compare_identical(void **state) {
  (void)state;
  char path[512], args[2048], out[16384];
  img a = img_new(16, 16);
  img_random_hdr(&a);
  snprintf(path, sizeof path, "%s/same.exr", tmpdir);
  write_pair(path, &a, &a);
  snprintf(args, sizeof args,
           "compare --frames '%s/same.exr' --reference '%s/same.exr' --ref-layer color "
           "--csv '%s/same.csv'",
           tmpdir, tmpdir, tmpdir);
  assert_int_equal(run_fovea(args, out, sizeof out), 0);
  assert_non_null(strstr(out, "inf  1.00000"));
  snprintf(path, sizeof path, "%s/same.csv", tmpdir);
  FILE *f = fopen(path, "r");
  assert_non_null(f);
  char line[4096];
  assert_non_null(fgets(line, sizeof line, f));
  assert_non_null(fgets(line, sizeof line, f));
  assert_non_null(strstr(line, ",0,inf,1,\n"));
  assert_non_null(fgets(line, sizeof line, f));
  assert_string_equal(line, "mean,,0,inf,1,\n");
  fclose(f);
  free(a.p);
}

static void test_cli_compare_errors(void **state) {
  (void)state;
  char path[512], args[2048], out[16384];
  img a = img_new(16, 16), b = img_new(16, 12);
  img_random_hdr(&a);
  img_random_hdr(&b);
  snprintf(path, sizeof path, "%s/only_color.exr", tmpdir);
  write_pair(path, &a, NULL);
  snprintf(args, sizeof args, "compare --frames '%s/only_color.exr' --reference '%s/only_color.exr'",
           tmpdir, tmpdir);
  assert_int_equal(run_fovea(args, out, sizeof out), 1);
  assert_non_null(strstr(out, "fovea compare: "));
  assert_non_null(strstr(out, "only_color.exr: no channel 'reference.R'"));

  snprintf(path, sizeof path, "%s/small.exr", tmpdir);
  write_pair(path, &b, &b);
  snprintf(args, sizeof args,
           "compare --frames '%s/only_color.exr' --reference '%s/small.exr' --ref-layer color",
           tmpdir, tmpdir);
  assert_int_equal(run_fovea(args, out, sizeof out), 1);
  assert_non_null(strstr(out, "only_color.exr vs "));
  assert_non_null(strstr(out, "16x16 vs 16x12"));

  snprintf(args, sizeof args, "compare --frames '%s/*.exr' --reference '%s/small.exr'", tmpdir,
           tmpdir);
  assert_int_equal(run_fovea(args, out, sizeof out), 1);
  assert_non_null(strstr(out, "files but --reference"));

  snprintf(args, sizeof args, "compare --frames '%s/none_*.exr' --reference x", tmpdir);
  assert_int_equal(run_fovea(args, out, sizeof out), 1);
  assert_non_null(strstr(out, "none_*.exr: no files match"));

  /* The CSV goes where asked or nowhere: an unwritable path fails cleanly. */
  snprintf(args, sizeof args,
           "compare --frames '%s/small.exr' --reference '%s/small.exr' --csv '%s/no/such/dir.csv'",
           tmpdir, tmpdir, tmpdir);
  assert_int_equal(run_fovea(args, out, sizeof out), 1);
  assert_non_null(strstr(out, "dir.csv"));

  assert_int_equal(run_fovea("compare --frames x", out, sizeof out), 2);
  assert_non_null(strstr(out, "--reference is required"));
  assert_int_equal(run_fovea("compare --help", out, sizeof out), 0);
  assert_non_null(strstr(out, "usage: fovea compare"));
  free(a.p);
  free(b.p);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_random_matches_numpy_small),
      cmocka_unit_test(test_random_matches_numpy_odd),
      cmocka_unit_test(test_random_matches_numpy_high_ssim),
      cmocka_unit_test(test_identical_images),
      cmocka_unit_test(test_constant_offset_closed_form),
      cmocka_unit_test(test_tonemap),
      cmocka_unit_test(test_nan_propagates),
      cmocka_unit_test(test_temporal_flicker),
      cmocka_unit_test(test_shape_errors),
      cmocka_unit_test(test_cli_compare_csv),
      cmocka_unit_test(test_cli_compare_identical),
      cmocka_unit_test(test_cli_compare_errors),
  };
  return cmocka_run_group_tests(tests, setup_dir, teardown_dir);
}
