/* f32 and f16 3x3 convolutions C -> C (stride 1, pad 1) at 1280x720, one
 * thread, every float variant this machine runs (avx512f, avx2), with the
 * same run's fp32 FMA peaks (zmm and ymm, register-only).  bench/kernels/fp_run.sh
 * builds and runs it (issue 17: fp16 at least as fast as fp32).
 *
 *   fp_conv_bench [--size WxH] [--reps N] [--shapes 16,32,14:32] [--band R]
 *
 * MACs count every tap: out_h * out_w * out_c * in_c * 9.  Each repeat computes
 * the frame as bands of R rows (default 16) and runs the variants in turn, so
 * every repeat sees each variant under the same machine load.  Per variant:
 *   median  median frame wall time over the repeats;
 *   cpu     median frame CPU time of this thread (CLOCK_THREAD_CPUTIME_ID),
 *           which waiting for a core on a loaded machine does not inflate;
 *   best    sum over bands of each band's fastest repeat.
 * GMAC/s from cpu against the peak is the figure to compare across runs. */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "../../runtime/kernels/conv2d_s8.h"
#include "fovea/fp16.h"
#include "bench_time.h"

static void *xaligned(size_t n) {
  void *p = aligned_alloc(FV_CONV_ALIGN, fv_conv_align_up(n ? n : 1, FV_CONV_ALIGN));
  if (!p) {
    fprintf(stderr, "out of memory (%zu bytes)\n", n);
    exit(1);
  }
  return p;
}

static uint32_t rng = 1;
static float rnd_unit(void) {
  rng ^= rng << 13, rng ^= rng >> 17, rng ^= rng << 5;
  return (float)(rng >> 8) * (2.0f / 16777216.0f) - 1.0f;
}

/* --- the same run's fp32 FMA peak: 16 (zmm) or 14 (ymm) independent chains --- */

#define R14(M) M(0) M(1) M(2) M(3) M(4) M(5) M(6) M(7) M(8) M(9) M(10) M(11) M(12) M(13)
#if defined(__AVX512F__)
static void fma_zmm(long iters) {
#define F(i) "vfmadd231ps %%zmm17, %%zmm16, %%zmm" #i "\n\t"
  for (long i = 0; i < iters; i++) __asm__ volatile(R14(F) F(14) F(15)::: "memory");
#undef F
}
#endif
#if defined(__FMA__)
static void fma_ymm(long iters) {
#define F(i) "vfmadd231ps %%ymm15, %%ymm14, %%ymm" #i "\n\t"
  for (long i = 0; i < iters; i++) __asm__ volatile(R14(F)::: "memory");
#undef F
}
#endif

#if defined(__AVX512F__) || defined(__FMA__)
/* GMAC/s, median over 21 runs of CPU time */
static double peak_gmacs(void (*fn)(long), double macs_per_iter) {
  const long iters = 200000;
  double t[21];
  for (int r = 0; r < 21; r++) {
    double t0 = clock_s(CLOCK_THREAD_CPUTIME_ID);
    fn(iters);
    t[r] = clock_s(CLOCK_THREAD_CPUTIME_ID) - t0;
  }
  return (double)iters * macs_per_iter / median(t, 21) * 1e-9;
}
#endif

/* --- variants ------------------------------------------------------------------ */

typedef struct variant {
  int f16;
  fv_conv_isa isa;
  void *packed, *scratch, *x, *y;
  double *wall, *cpu, *band_best;
} variant;

static void run_band(const variant *v, const fv_conv2d_params *g, int oy0, int oy1) {
  int rc = v->f16 ? fv_conv2d_f16_run(v->isa, g, v->packed, v->x, v->y, oy0, oy1, v->scratch)
                  : fv_conv2d_f32_run(v->isa, g, v->packed, v->x, v->y, oy0, oy1, v->scratch);
  if (rc) {
    fprintf(stderr, "run failed (%s)\n", fv_conv_isa_name(v->isa));
    exit(1);
  }
}

static int add_variants(variant *vs, int n, const fv_conv2d_params *g, const float *xf, const float *wf,
                        const float *bf, int band) {
  const size_t nx = (size_t)g->in_c * g->in_h * g->in_w, ny = (size_t)g->out_c * g->out_h * g->out_w;
  const size_t nw = (size_t)g->out_c * g->in_c * 9;
  static const fv_conv_isa isas[] = {FV_ISA_AVX512F, FV_ISA_AVX2, FV_ISA_NEON, FV_ISA_NEONFP16};
  for (int f16 = 0; f16 < 2; f16++)
    for (size_t k = 0; k < sizeof isas / sizeof isas[0]; k++) {
      const fv_conv_isa isa = isas[k];
      if (!(f16 ? fv_conv2d_f16_isa_available(isa) : fv_conv2d_f32_isa_available(isa))) continue;
      variant *v = &vs[n++];
      v->f16 = f16, v->isa = isa;
      if (f16) {
        uint16_t *xh = xaligned(2 * nx), *wh = xaligned(2 * nw), *bh = xaligned(2 * (size_t)g->out_c);
        for (size_t i = 0; i < nx; i++) xh[i] = fv_f16_from_f32(xf[i]);
        for (size_t i = 0; i < nw; i++) wh[i] = fv_f16_from_f32(wf[i]);
        for (int o = 0; o < g->out_c; o++) bh[o] = fv_f16_from_f32(bf[o]);
        v->packed = xaligned(fv_conv2d_f16_packed_size(isa, g));
        v->scratch = xaligned(fv_conv2d_f16_scratch_size(isa, g, band));
        fv_conv2d_f16_pack(isa, g, wh, bh, v->packed);
        v->x = xh, v->y = xaligned(2 * ny);
        free(wh), free(bh);
      } else {
        v->packed = xaligned(fv_conv2d_f32_packed_size(isa, g));
        v->scratch = xaligned(fv_conv2d_f32_scratch_size(isa, g, band));
        fv_conv2d_f32_pack(isa, g, wf, bf, v->packed);
        v->x = (void *)xf, v->y = xaligned(4 * ny);
      }
    }
  return n;
}

static double peak_zmm, peak_ymm;  /* the tiers' fp32 FMA peaks of this run */

static void bench_shape(int cin, int cout, int W, int H, int reps, int band) {
  const fv_conv2d_params g = {.in_c = cin, .in_h = H, .in_w = W, .out_c = cout, .out_h = H, .out_w = W, .k_h = 3,
                              .k_w = 3, .stride_h = 1, .stride_w = 1, .pad_top = 1, .pad_left = 1, .dil_h = 1,
                              .dil_w = 1, .act = {FV_UNARY_IDENTITY, 0, 0}};
  const size_t nx = (size_t)cin * H * W, nw = (size_t)cout * cin * 9;
  float *xf = xaligned(4 * nx), *wf = xaligned(4 * nw), *bf = xaligned(4 * (size_t)cout);
  for (size_t i = 0; i < nx; i++) xf[i] = rnd_unit();
  for (size_t i = 0; i < nw; i++) wf[i] = rnd_unit() * 0.2f;
  for (int o = 0; o < cout; o++) bf[o] = rnd_unit();
  variant vs[8];
  const int nv = add_variants(vs, 0, &g, xf, wf, bf, band), nb = (H + band - 1) / band;
  for (int i = 0; i < nv; i++) {
    vs[i].wall = xaligned(sizeof(double) * (size_t)reps), vs[i].cpu = xaligned(sizeof(double) * (size_t)reps);
    vs[i].band_best = xaligned(sizeof(double) * (size_t)nb);
    for (int b = 0; b < nb; b++) vs[i].band_best[b] = 1e30;
    run_band(&vs[i], &g, 0, H);  /* warm-up */
  }
  for (int r = 0; r < reps; r++)
    for (int i = 0; i < nv; i++) {
      double wall = 0, c0 = clock_s(CLOCK_THREAD_CPUTIME_ID);
      for (int b = 0; b < nb; b++) {
        const int oy1 = (b + 1) * band < H ? (b + 1) * band : H;
        double t0 = clock_s(CLOCK_MONOTONIC);
        run_band(&vs[i], &g, b * band, oy1);
        const double d = clock_s(CLOCK_MONOTONIC) - t0;
        wall += d;
        if (d < vs[i].band_best[b]) vs[i].band_best[b] = d;
      }
      vs[i].cpu[r] = clock_s(CLOCK_THREAD_CPUTIME_ID) - c0, vs[i].wall[r] = wall;
    }
  const double macs = (double)H * W * cout * cin * 9;
  double cpu_f32[FV_CONV_ISA_COUNT] = {0};
  for (int i = 0; i < nv; i++) {
    variant *v = &vs[i];
    double best = 0;
    for (int b = 0; b < nb; b++) best += v->band_best[b];
    const double wall = median(v->wall, reps), cpu = median(v->cpu, reps);
    if (!v->f16) cpu_f32[v->isa] = cpu;
    const double peak = v->isa == FV_ISA_AVX512F ? peak_zmm : v->isa == FV_ISA_AVX2 ? peak_ymm : 0;
    printf("| %s | %-8s | %3d -> %-3d | %8.1f | %8.1f | %7.1f | %7.1f | %7.1f | %5.1f%% |", v->f16 ? "f16" : "f32",
           fv_conv_isa_name(v->isa), cin, cout, wall * 1e3, cpu * 1e3, macs / wall * 1e-9, macs / cpu * 1e-9,
           macs / best * 1e-9, peak > 0 ? 100 * macs / cpu * 1e-9 / peak : 0.0);
    if (v->f16 && cpu_f32[v->isa] > 0) printf(" %5.2f |\n", cpu_f32[v->isa] / cpu);
    else printf("   -   |\n");
  }
  for (int i = 0; i < nv; i++) {
    if (vs[i].f16) free(vs[i].x);
    free(vs[i].packed), free(vs[i].scratch), free(vs[i].y), free(vs[i].wall), free(vs[i].cpu), free(vs[i].band_best);
  }
  free(xf), free(wf), free(bf);
}

int main(int argc, char **argv) {
  int W = 1280, H = 720, reps = 9, band = 16;
  const char *shapes = "16,32";
  for (int i = 1; i < argc; i++) {
    if (!strcmp(argv[i], "--size") && i + 1 < argc && sscanf(argv[i + 1], "%dx%d", &W, &H) == 2) i++;
    else if (!strcmp(argv[i], "--reps") && i + 1 < argc) reps = atoi(argv[++i]);
    else if (!strcmp(argv[i], "--band") && i + 1 < argc) band = atoi(argv[++i]);
    else if (!strcmp(argv[i], "--shapes") && i + 1 < argc) shapes = argv[++i];
    else {
      fprintf(stderr, "usage: %s [--size WxH] [--reps N] [--shapes 16,32,14:32] [--band R]\n", argv[0]);
      return 2;
    }
  }
  if (reps < 1) reps = 1;
  if (band < 1 || band > H) band = H;
#if defined(__AVX512F__)
  peak_zmm = peak_gmacs(fma_zmm, 16.0 * 16);
#endif
#if defined(__FMA__)
  peak_ymm = peak_gmacs(fma_ymm, 14.0 * 8);
#endif
  printf("fp32 FMA peak, register-only, median CPU time of 21: zmm %.1f, ymm %.1f GMAC/s (0: not built)\n", peak_zmm,
         peak_ymm);
  printf("3x3 conv, stride 1, pad 1, %dx%d, 1 thread, %d repeats (variants interleaved), bands of %d rows; "
         "cpu/peak against the variant's tier (avx512f: zmm, avx2: ymm)\n\n", W, H, reps, band);
  printf("| type | variant  | channels   | ms wall  | ms cpu   | GMAC/s wall | GMAC/s cpu | GMAC/s best | cpu/peak | "
         "f16 vs f32 (cpu) |\n");
  printf("|---|---|---|---|---|---|---|---|---|---|\n");
  char list[256];
  snprintf(list, sizeof list, "%s", shapes);
  for (char *tok = strtok(list, ","); tok; tok = strtok(NULL, ",")) {
    int cin = 0, cout = 0;
    if (sscanf(tok, "%d:%d", &cin, &cout) != 2) cout = cin = atoi(tok);
    if (cin >= 1 && cout >= 1) bench_shape(cin, cout, W, H, reps, band);
  }
  return 0;
}
