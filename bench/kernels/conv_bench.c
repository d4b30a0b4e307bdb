/* 3x3 convolutions C -> C (stride 1, pad 1) at 1280x720, one thread: GMAC/s of
 * every convolution variant compiled for this machine next to the reference
 * kernels.  bench/kernels/run.sh builds and runs it.
 *
 *   conv_bench [--size WxH] [--reps N] [--shapes 16,21,32,43,14:32,32:3] [--band R] [--no-ref]
 *
 * A shape is C (C -> C) or CIN:COUT.  MACs count every tap, padding included:
 * out_h * out_w * out_c * in_c * 9.
 *
 * Each repeat computes the whole frame as row bands of R rows (default 16,
 * the way the generated code calls the kernels: fv_conv2d_*_run per band),
 * timing every band.  Two numbers per variant:
 *   median  the median over repeats of the frame time (sum of its bands);
 *   best    the sum over bands of each band's fastest repeat: the frame time
 *           without interference.  This machine is shared (other jobs run
 *           beside the benchmark), and a frame of 10-100 ms is often
 *           preempted; a band of a few ms usually is not.
 * The register-only VNNI / FMA peaks (as bench/peak/peak.c measures them) are
 * measured in the same process before and after, best of 50 short runs.
 * The reference kernels cannot run a row range: they are timed on one band of
 * the same width (the work per row is the same) and scaled to the frame. */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "../../runtime/kernels/conv2d_s8.h"
#include "fovea/fp16.h"
#include "fovea/kernels.h"

static double now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static int cmp_double(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

static void *xaligned(size_t n) {
  void *p = aligned_alloc(FV_CONV_ALIGN, fv_conv_align_up(n ? n : 1, FV_CONV_ALIGN));
  if (!p) {
    fprintf(stderr, "out of memory (%zu bytes)\n", n);
    exit(1);
  }
  return p;
}

static uint32_t rng = 1;
static uint32_t rnd(void) {
  rng ^= rng << 13, rng ^= rng >> 17, rng ^= rng << 5;
  return rng;
}

/* --- peaks ------------------------------------------------------------------- */

#if defined(__AVX512VNNI__) && defined(__AVX512F__)
#define PEAK_X86 1
#define R16(M) M(0) M(1) M(2) M(3) M(4) M(5) M(6) M(7) M(8) M(9) M(10) M(11) M(12) M(13) M(14) M(15)
static double peak_run(int fma, long iters) {
  double t0 = now();
  if (fma) {
#define F(i) "vfmadd231ps %%zmm17, %%zmm16, %%zmm" #i "\n\t"
    for (long i = 0; i < iters; i++) __asm__ volatile(R16(F) ::: "memory");
#undef F
  } else {
#define D(i) "vpdpbusd %%zmm17, %%zmm16, %%zmm" #i "\n\t"
    for (long i = 0; i < iters; i++) __asm__ volatile(R16(D) ::: "memory");
#undef D
  }
  return now() - t0;
}
static double peak_gmacs(int fma) {  /* best of 50 runs of 3.2 M instructions */
  const long iters = 200000;
  double t = 1e30;
  for (int r = 0; r < 50; r++) {
    double d = peak_run(fma, iters);
    t = d < t ? d : t;
  }
  return (double)iters * 16 * (fma ? 16 : 64) / t * 1e-9;
}
#endif

/* --- timing ------------------------------------------------------------------- */

typedef enum { J_S8, J_F32, J_F16 } job_kind;
typedef struct job {
  job_kind kind;
  fv_conv_isa isa;
  const fv_conv2d_s8_params *p8;
  const fv_conv2d_params *g;
  const void *packed, *x;
  void *y, *scratch;
} job;

static void run_job(const job *j, int oy0, int oy1) {
  int rc = 0;
  switch (j->kind) {
  case J_S8: rc = fv_conv2d_s8_run(j->isa, j->p8, j->packed, j->x, j->y, oy0, oy1, j->scratch); break;
  case J_F32: rc = fv_conv2d_f32_run(j->isa, j->g, j->packed, j->x, j->y, oy0, oy1, j->scratch); break;
  case J_F16: rc = fv_conv2d_f16_run(j->isa, j->g, j->packed, j->x, j->y, oy0, oy1, j->scratch); break;
  }
  if (rc) {
    fprintf(stderr, "run failed (%s)\n", fv_conv_isa_name(j->isa));
    exit(1);
  }
}

typedef struct result {
  double median, best;  /* seconds per frame */
} result;

static result time_job(const job *j, int H, int band, int reps) {
  const int nb = (H + band - 1) / band;
  double *tb = xaligned(sizeof *tb * (size_t)nb * reps), *frame = xaligned(sizeof *frame * reps);
  run_job(j, 0, H);  /* warm-up */
  for (int r = 0; r < reps; r++) {
    frame[r] = 0;
    for (int b = 0; b < nb; b++) {
      const int oy1 = (b + 1) * band < H ? (b + 1) * band : H;
      double t0 = now();
      run_job(j, b * band, oy1);
      tb[(size_t)b * reps + r] = now() - t0;
      frame[r] += tb[(size_t)b * reps + r];
    }
  }
  result res = {0, 0};
  qsort(frame, (size_t)reps, sizeof *frame, cmp_double);
  res.median = reps % 2 ? frame[reps / 2] : 0.5 * (frame[reps / 2 - 1] + frame[reps / 2]);
  for (int b = 0; b < nb; b++) {
    double m = 1e30;
    for (int r = 0; r < reps; r++) m = tb[(size_t)b * reps + r] < m ? tb[(size_t)b * reps + r] : m;
    res.best += m;
  }
  free(tb), free(frame);
  return res;
}

static double peak_s8, peak_f32;

static void print_row(const char *dtype, const char *variant, int cin, int cout, double macs, result r,
                      double ref_gmacs) {
  const double gm = macs / r.median * 1e-9, gb = macs / r.best * 1e-9;
  const double peak = dtype[0] == 's' ? peak_s8 : peak_f32;
  printf("| %-4s | %-10s | %3d -> %-3d | %8.2f | %8.2f | %8.2f |", dtype, variant, cin, cout, r.median * 1e3, gm, gb);
  if (peak > 0) printf(" %5.1f%% |", 100 * gb / peak);
  else printf("     -  |");
  if (ref_gmacs > 0) printf(" %7.1fx |\n", gm / ref_gmacs);
  else printf("      -  |\n");
  fflush(stdout);
}

static fv_conv2d_params geom(int cin, int cout, int h, int w) {
  return (fv_conv2d_params){.in_c = cin, .in_h = h, .in_w = w, .out_c = cout, .out_h = h, .out_w = w, .k_h = 3,
                            .k_w = 3, .stride_h = 1, .stride_w = 1, .pad_top = 1, .pad_left = 1, .dil_h = 1,
                            .dil_w = 1, .act = {FV_UNARY_IDENTITY, 0, 0}};
}

/* The reference on one band of `band` rows, scaled to H rows. */
static result time_ref(int s8, const fv_conv2d_s8_params *p, const fv_conv2d_params *g, const void *x,
                       const void *w, const void *bias, void *y, int H, int band, int reps) {
  const int n = reps < 3 ? reps : 3;
  double t[3];
  for (int r = 0; r < n; r++) {
    double t0 = now();
    if (s8) fv_conv2d_s8_ref(p, x, w, y);
    else fv_conv2d_f32_ref(g, x, w, bias, y);
    t[r] = now() - t0;
  }
  qsort(t, (size_t)n, sizeof t[0], cmp_double);
  result res = {t[n / 2] * H / band, t[0] * H / band};
  return res;
}

int main(int argc, char **argv) {
  int W = 1280, H = 720, reps = 15, do_ref = 1, band = 16;
  const char *shapes = "16,21,32,43";
  for (int i = 1; i < argc; i++) {
    if (!strcmp(argv[i], "--size") && i + 1 < argc && sscanf(argv[i + 1], "%dx%d", &W, &H) == 2) i++;
    else if (!strcmp(argv[i], "--reps") && i + 1 < argc) reps = atoi(argv[++i]);
    else if (!strcmp(argv[i], "--band") && i + 1 < argc) band = atoi(argv[++i]);
    else if (!strcmp(argv[i], "--shapes") && i + 1 < argc) shapes = argv[++i];
    else if (!strcmp(argv[i], "--no-ref")) do_ref = 0;
    else {
      fprintf(stderr, "usage: %s [--size WxH] [--reps N] [--shapes 16,32,14:32] [--band R] [--no-ref]\n", argv[0]);
      return 2;
    }
  }
  if (reps < 1) reps = 1;
  if (band < 1 || band > H) band = H;
  const int ref_band = H < 72 ? H : 72;
#ifdef PEAK_X86
  peak_s8 = peak_gmacs(0), peak_f32 = peak_gmacs(1);
  printf("register-only peak (best of 50): int8 vpdpbusd zmm %.1f GMAC/s, fp32 vfmadd zmm %.1f GMAC/s\n", peak_s8,
         peak_f32);
#endif
  printf("3x3 conv, stride 1, pad 1, %dx%d, 1 thread, %d repeats, bands of %d rows (reference: one %d-row band, "
         "scaled)\n\n",
         W, H, reps, band, ref_band);
  printf("| type | variant    | channels   | ms (med) | GMAC/s median | GMAC/s best | best/peak | median vs ref |\n");
  printf("|------|------------|------------|----------|----------|----------|--------|----------|\n");

  char list[256];
  snprintf(list, sizeof list, "%s", shapes);
  for (char *tok = strtok(list, ","); tok; tok = strtok(NULL, ",")) {
    int cin = 0, cout = 0;
    if (sscanf(tok, "%d:%d", &cin, &cout) != 2) cout = cin = atoi(tok);
    if (cin < 1 || cout < 1) continue;
    const fv_conv2d_params g = geom(cin, cout, H, W), gb = geom(cin, cout, ref_band, W);
    const double macs = (double)H * W * cout * cin * 9;
    const size_t nx = (size_t)cin * H * W, ny = (size_t)cout * H * W, nw = (size_t)cout * cin * 9;

    /* --- int8 --- */
    int8_t *x = xaligned(nx), *y = xaligned(ny), *w = xaligned(nw);
    int32_t *bias = xaligned(sizeof *bias * cout);
    fv_requant *rq = xaligned(sizeof *rq * cout);
    for (size_t i = 0; i < nx; i++) x[i] = (int8_t)(rnd() % 256 - 128);
    for (size_t i = 0; i < nw; i++) w[i] = (int8_t)(rnd() % 255 - 127);
    for (int o = 0; o < cout; o++) bias[o] = (int32_t)(rnd() % 20001) - 10000, rq[o] = (fv_requant){1518500250, 44};
    fv_conv2d_s8_params p = {.geom = g, .in_zp = -3, .out_zp = 5, .out_min = -128, .out_max = 127, .bias = bias,
                             .rq_pos = rq, .rq_neg = rq};
    double ref_gmacs = 0;
    if (do_ref) {
      fv_conv2d_s8_params pb = p;
      pb.geom = gb;
      const result r = time_ref(1, &pb, NULL, x, w, NULL, y, H, ref_band, reps);
      ref_gmacs = macs / r.median * 1e-9;
      print_row("s8", "reference", cin, cout, macs, r, 0);
    }
    for (fv_conv_isa isa = FV_ISA_REF; isa < FV_CONV_ISA_COUNT; isa++) {
      if (isa == FV_ISA_REF || !fv_conv2d_s8_isa_available(isa)) continue;
      void *packed = xaligned(fv_conv2d_s8_packed_size(isa, &g));
      void *scratch = xaligned(fv_conv2d_s8_scratch_size(isa, &g, band));
      fv_conv2d_s8_pack(isa, &p, w, packed);
      const job j = {J_S8, isa, &p, &g, packed, x, y, scratch};
      print_row("s8", fv_conv_isa_name(isa), cin, cout, macs, time_job(&j, H, band, reps), ref_gmacs);
      free(packed), free(scratch);
    }
    free(x), free(y), free(w), free(bias), free(rq);

    /* --- f32 / f16 --- */
    float *xf = xaligned(nx * 4), *yf = xaligned(ny * 4), *wf = xaligned(nw * 4), *bf = xaligned((size_t)cout * 4);
    for (size_t i = 0; i < nx; i++) xf[i] = (float)(rnd() % 2001) * 1e-3f - 1.0f;
    for (size_t i = 0; i < nw; i++) wf[i] = (float)(rnd() % 2001) * 1e-3f - 1.0f;
    for (int o = 0; o < cout; o++) bf[o] = 0.25f;
    ref_gmacs = 0;
    if (do_ref) {
      const result r = time_ref(0, NULL, &gb, xf, wf, bf, yf, H, ref_band, reps);
      ref_gmacs = macs / r.median * 1e-9;
      print_row("f32", "reference", cin, cout, macs, r, 0);
    }
    for (fv_conv_isa isa = FV_ISA_REF; isa < FV_CONV_ISA_COUNT; isa++) {
      if (isa == FV_ISA_REF || !fv_conv2d_f32_isa_available(isa)) continue;
      void *packed = xaligned(fv_conv2d_f32_packed_size(isa, &g));
      void *scratch = xaligned(fv_conv2d_f32_scratch_size(isa, &g, band));
      fv_conv2d_f32_pack(isa, &g, wf, bf, packed);
      const job j = {J_F32, isa, NULL, &g, packed, xf, yf, scratch};
      print_row("f32", fv_conv_isa_name(isa), cin, cout, macs, time_job(&j, H, band, reps), ref_gmacs);
      free(packed), free(scratch);
    }
    for (fv_conv_isa isa = FV_ISA_REF; isa < FV_CONV_ISA_COUNT; isa++) {
      if (isa == FV_ISA_REF || !fv_conv2d_f16_isa_available(isa)) continue;
      uint16_t *xh = xaligned(nx * 2), *yh = xaligned(ny * 2), *wh = xaligned(nw * 2), *bh = xaligned((size_t)cout * 2);
      for (size_t i = 0; i < nx; i++) xh[i] = fv_f16_from_f32(xf[i]);
      for (size_t i = 0; i < nw; i++) wh[i] = fv_f16_from_f32(wf[i]);
      for (int o = 0; o < cout; o++) bh[o] = fv_f16_from_f32(bf[o]);
      void *packed = xaligned(fv_conv2d_f16_packed_size(isa, &g));
      void *scratch = xaligned(fv_conv2d_f16_scratch_size(isa, &g, band));
      fv_conv2d_f16_pack(isa, &g, wh, bh, packed);
      const job j = {J_F16, isa, NULL, &g, packed, xh, yh, scratch};
      print_row("f16", fv_conv_isa_name(isa), cin, cout, macs, time_job(&j, H, band, reps), ref_gmacs);
      free(packed), free(scratch), free(xh), free(yh), free(wh), free(bh);
    }
    free(xf), free(yf), free(wf), free(bf);
  }
#ifdef PEAK_X86
  printf("\nregister-only peak after: int8 %.1f GMAC/s, fp32 %.1f GMAC/s (before: %.1f, %.1f)\n", peak_gmacs(0),
         peak_gmacs(1), peak_s8, peak_f32);
#endif
  return 0;
}
