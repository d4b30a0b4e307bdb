/* 3x3 convolutions C -> C (stride 1, pad 1) at 1280x720, one thread: GMAC/s
 * (median of the repeats) of every convolution variant compiled for this
 * machine next to the reference kernels.  bench/kernels/run.sh builds and runs it.
 *
 *   conv_bench [--size WxH] [--reps N] [--shapes 16,21,32,43,14:32,32:3] [--no-ref]
 *
 * A shape is C (C -> C) or CIN:COUT.  MACs count every tap, padding included:
 * out_h * out_w * out_c * in_c * 9.  The references are timed on a band of
 * 72 output rows of the same width (they are row-independent) and scaled. */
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

#define MAX_REPS 64
typedef struct timing {
  double t[MAX_REPS];
  int n;
} timing;
static double median(timing *tm) {
  qsort(tm->t, (size_t)tm->n, sizeof tm->t[0], cmp_double);
  return tm->n % 2 ? tm->t[tm->n / 2] : 0.5 * (tm->t[tm->n / 2 - 1] + tm->t[tm->n / 2]);
}

static fv_conv2d_params geom(int cin, int cout, int h, int w) {
  return (fv_conv2d_params){.in_c = cin, .in_h = h, .in_w = w, .out_c = cout, .out_h = h, .out_w = w, .k_h = 3,
                            .k_w = 3, .stride_h = 1, .stride_w = 1, .pad_top = 1, .pad_left = 1, .dil_h = 1,
                            .dil_w = 1, .act = {FV_UNARY_IDENTITY, 0, 0}};
}

static void print_row(const char *dtype, const char *variant, int cin, int cout, double macs, double sec,
                      double ref_gmacs) {
  const double g = macs / sec * 1e-9;
  printf("| %-4s | %-14s | %3d -> %-3d | %8.2f | %8.2f |", dtype, variant, cin, cout, sec * 1e3, g);
  if (ref_gmacs > 0) printf(" %7.1fx |\n", g / ref_gmacs);
  else printf("      -  |\n");
  fflush(stdout);
}

int main(int argc, char **argv) {
  int W = 1280, H = 720, reps = 7, do_ref = 1;
  const char *shapes = "16,21,32,43";
  for (int i = 1; i < argc; i++) {
    if (!strcmp(argv[i], "--size") && i + 1 < argc && sscanf(argv[i + 1], "%dx%d", &W, &H) == 2) i++;
    else if (!strcmp(argv[i], "--reps") && i + 1 < argc) reps = atoi(argv[++i]);
    else if (!strcmp(argv[i], "--shapes") && i + 1 < argc) shapes = argv[++i];
    else if (!strcmp(argv[i], "--no-ref")) do_ref = 0;
    else {
      fprintf(stderr, "usage: %s [--size WxH] [--reps N] [--shapes 16,32,14:32] [--no-ref]\n", argv[0]);
      return 2;
    }
  }
  if (reps < 1) reps = 1;
  if (reps > MAX_REPS) reps = MAX_REPS;
  const int band = H < 72 ? H : 72;
  printf("3x3 conv, stride 1, pad 1, %dx%d, 1 thread, median of %d (reference: %d-row band, scaled)\n\n", W, H, reps,
         band);
  printf("| type | variant        | channels   |    ms    |  GMAC/s  | vs ref   |\n");
  printf("|------|----------------|------------|----------|----------|----------|\n");

  char list[256];
  snprintf(list, sizeof list, "%s", shapes);
  for (char *tok = strtok(list, ","); tok; tok = strtok(NULL, ",")) {
    int cin = 0, cout = 0;
    if (sscanf(tok, "%d:%d", &cin, &cout) != 2) cout = cin = atoi(tok);
    if (cin < 1 || cout < 1) continue;
    const fv_conv2d_params g = geom(cin, cout, H, W), gb = geom(cin, cout, band, W);
    const double macs = (double)H * W * cout * cin * 9, macs_band = (double)band * W * cout * cin * 9;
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
      timing tm = {.n = 0};
      for (int r = 0; r < (reps < 3 ? reps : 3); r++) {
        double t0 = now();
        fv_conv2d_s8_ref(&pb, x, w, y);
        tm.t[tm.n++] = now() - t0;
      }
      const double t = median(&tm);
      ref_gmacs = macs_band / t * 1e-9;
      print_row("s8", "reference", cin, cout, macs, t * H / band, 0);
    }
    for (fv_conv_isa isa = FV_ISA_REF; isa < FV_CONV_ISA_COUNT; isa++) {
      if (isa == FV_ISA_REF || !fv_conv2d_s8_isa_available(isa)) continue;
      void *packed = xaligned(fv_conv2d_s8_packed_size(isa, &g));
      void *scratch = xaligned(fv_conv2d_s8_scratch_size(isa, &g, H));
      fv_conv2d_s8_pack(isa, &p, w, packed);
      fv_conv2d_s8_run(isa, &p, packed, x, y, 0, H, scratch);  /* warm-up */
      timing tm = {.n = 0};
      for (int r = 0; r < reps; r++) {
        double t0 = now();
        fv_conv2d_s8_run(isa, &p, packed, x, y, 0, H, scratch);
        tm.t[tm.n++] = now() - t0;
      }
      print_row("s8", fv_conv_isa_name(isa), cin, cout, macs, median(&tm), ref_gmacs);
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
      timing tm = {.n = 0};
      for (int r = 0; r < (reps < 3 ? reps : 3); r++) {
        double t0 = now();
        fv_conv2d_f32_ref(&gb, xf, wf, bf, yf);
        tm.t[tm.n++] = now() - t0;
      }
      const double t = median(&tm);
      ref_gmacs = macs_band / t * 1e-9;
      print_row("f32", "reference", cin, cout, macs, t * H / band, 0);
    }
    for (fv_conv_isa isa = FV_ISA_REF; isa < FV_CONV_ISA_COUNT; isa++) {
      if (isa == FV_ISA_REF || !fv_conv2d_f32_isa_available(isa)) continue;
      void *packed = xaligned(fv_conv2d_f32_packed_size(isa, &g));
      void *scratch = xaligned(fv_conv2d_f32_scratch_size(isa, &g, H));
      fv_conv2d_f32_pack(isa, &g, wf, bf, packed);
      fv_conv2d_f32_run(isa, &g, packed, xf, yf, 0, H, scratch);
      timing tm = {.n = 0};
      for (int r = 0; r < reps; r++) {
        double t0 = now();
        fv_conv2d_f32_run(isa, &g, packed, xf, yf, 0, H, scratch);
        tm.t[tm.n++] = now() - t0;
      }
      print_row("f32", fv_conv_isa_name(isa), cin, cout, macs, median(&tm), ref_gmacs);
      free(packed), free(scratch);
    }
    for (fv_conv_isa isa = FV_ISA_REF; isa < FV_CONV_ISA_COUNT; isa++) {
      if (isa == FV_ISA_REF || !fv_conv2d_f16_isa_available(isa)) continue;
      uint16_t *xh = xaligned(nx * 2), *yh = xaligned(ny * 2), *wh = xaligned(nw * 2), *bh = xaligned((size_t)cout * 2);
      for (size_t i = 0; i < nx; i++) xh[i] = fv_f16_from_f32(xf[i]);
      for (size_t i = 0; i < nw; i++) wh[i] = fv_f16_from_f32(wf[i]);
      for (int o = 0; o < cout; o++) bh[o] = fv_f16_from_f32(bf[o]);
      void *packed = xaligned(fv_conv2d_f16_packed_size(isa, &g));
      void *scratch = xaligned(fv_conv2d_f16_scratch_size(isa, &g, H));
      fv_conv2d_f16_pack(isa, &g, wh, bh, packed);
      fv_conv2d_f16_run(isa, &g, packed, xh, yh, 0, H, scratch);
      timing tm = {.n = 0};
      for (int r = 0; r < reps; r++) {
        double t0 = now();
        fv_conv2d_f16_run(isa, &g, packed, xh, yh, 0, H, scratch);
        tm.t[tm.n++] = now() - t0;
      }
      print_row("f16", fv_conv_isa_name(isa), cin, cout, macs, median(&tm), ref_gmacs);
      free(packed), free(scratch), free(xh), free(yh), free(wh), free(bh);
    }
    free(xf), free(yf), free(wf), free(bf);
  }
  return 0;
}
