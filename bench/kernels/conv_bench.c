/* 3x3 convolutions C -> C (stride 1, pad 1) at 1280x720, one thread: GMAC/s of
 * every convolution variant compiled for this machine next to the reference
 * kernels.  bench/kernels/run.sh builds and runs it.
 *
 *   conv_bench [--size WxH] [--reps N] [--shapes 16,21,32,43,14:32,32:3] [--band R] [--no-ref] [--int8]
 *
 * --int8 skips the float variants.
 *
 * A shape is C (C -> C) or CIN:COUT.  MACs count every tap, padding included:
 * out_h * out_w * out_c * in_c * 9.
 *
 * Each repeat computes the whole frame as row bands of R rows (default 16,
 * the way the generated code calls the kernels: fv_conv2d_*_run per band),
 * timing every band.  Two numbers per variant:
 *   median  the median over repeats of the frame time (sum of its bands);
 *   best    the sum over bands of each band's fastest repeat: the frame time
 *           without interference;
 *   CPU     the median over repeats of the thread's CPU time per frame
 *           (CLOCK_THREAD_CPUTIME_ID: preemption excluded, a busy SMT sibling
 *           not).  This machine is shared (other jobs run
 *           beside the benchmark), and a frame of 10-100 ms is often
 *           preempted; a band of a few ms usually is not.
 * The register-only peaks (vpdpbusd zmm and ymm, the AVX2 int8 chain vpmaddubsw +
 * vpmaddwd + vpaddd, vfmadd zmm/ymm) are measured in the same process before
 * and after, best of 50 short runs; best/peak sets each variant against the
 * peak of its own instructions (avx2 rows against the ymm chain, avxvnni rows
 * against vpdpbusd ymm).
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
static uint32_t rnd(void) {
  rng ^= rng << 13, rng ^= rng >> 17, rng ^= rng << 5;
  return rng;
}

/* --- peaks ------------------------------------------------------------------- */

#if defined(__x86_64__)
#define PEAK_X86 1
#include <cpuid.h>
/* Register-only loops on fixed registers (no memory traffic), chosen at run
 * time by cpuid, so a -march=haswell build measures the AVX2 peak too:
 *   vnni512  vpdpbusd zmm: 64 u8*s8 MACs per instruction, 16 accumulators;
 *   avx2 s8  vpmaddubsw + vpmaddwd (by ones) + vpaddd ymm, the AVX2 int8 chain
 *            of XNNPACK and bench/peak/peak.c: 32 MACs per chain, 12 chains per
 *            iteration into 6 accumulators;
 *   fma512 / fma256  vfmadd231ps: 16 / 8 MACs;
 *   madd16   vpmaddwd + vpaddd ymm on int16 pairs, the avx2 kernel's own
 *            instructions: 16 MACs per pair, 12 pairs (its ceiling, for context);
 *   vnni256  VEX vpdpbusd ymm (AVX-VNNI): 32 MACs per instruction, 12 accumulators. */
#define R16(M) M(0) M(1) M(2) M(3) M(4) M(5) M(6) M(7) M(8) M(9) M(10) M(11) M(12) M(13) M(14) M(15)
#define R12(M) M(0) M(1) M(2) M(3) M(4) M(5) M(6) M(7) M(8) M(9) M(10) M(11)
typedef enum { PK_VNNI512, PK_FMA512, PK_S8_AVX2, PK_FMA256, PK_MADD16, PK_VNNI256, PK_COUNT } peak_kind;
__attribute__((target("avx512f,avx512vnni"), noinline)) static void peak_loop512(int fma, long iters) {
#define F(i) "vfmadd231ps %%zmm17, %%zmm16, %%zmm" #i "\n\t"
#define D(i) "vpdpbusd %%zmm17, %%zmm16, %%zmm" #i "\n\t"
  if (fma) for (long i = 0; i < iters; i++) __asm__ volatile(R16(F) ::: "memory");
  else for (long i = 0; i < iters; i++) __asm__ volatile(R16(D) ::: "memory");
#undef F
#undef D
}
__attribute__((target("avx2,fma"), noinline)) static void peak_loop256(int kind, long iters) {
  const int fma = kind == PK_FMA256;
  /* chain i: ymm(6+i) = maddubs(ymm13, ymm14), then maddwd by ymm15, then
   * ymm i += ymm(6+i).  The sources are zeroed first (no float denormals). */
  __asm__ volatile("vpxor %%xmm13, %%xmm13, %%xmm13\n\tvpxor %%xmm14, %%xmm14, %%xmm14\n\t"
                   "vpxor %%xmm15, %%xmm15, %%xmm15" ::: "xmm13", "xmm14", "xmm15");
#define CH(a, t) "vpmaddubsw %%ymm14, %%ymm13, %%ymm" #t "\n\t" "vpmaddwd %%ymm15, %%ymm" #t ", %%ymm" #t "\n\t" \
  "vpaddd %%ymm" #t ", %%ymm" #a ", %%ymm" #a "\n\t"
#define C6 CH(0, 6) CH(1, 7) CH(2, 8) CH(3, 9) CH(4, 10) CH(5, 11)
#define F(i) "vfmadd231ps %%ymm15, %%ymm14, %%ymm" #i "\n\t"
#define M(a, t) "vpmaddwd %%ymm14, %%ymm13, %%ymm" #t "\n\t" "vpaddd %%ymm" #t ", %%ymm" #a ", %%ymm" #a "\n\t"
#define M6 M(0, 6) M(1, 7) M(2, 8) M(3, 9) M(4, 10) M(5, 11)
  if (fma) for (long i = 0; i < iters; i++) __asm__ volatile(R12(F) ::: "memory");
  else if (kind == PK_MADD16) for (long i = 0; i < iters; i++) __asm__ volatile(M6 M6 ::: "memory");
  else for (long i = 0; i < iters; i++) __asm__ volatile(C6 C6 ::: "memory");
#undef M
#undef M6
#undef CH
#undef C6
#undef F
}
__attribute__((target("avx2,avxvnni"), noinline)) static void peak_loop_vnni256(long iters) {
  __asm__ volatile("vpxor %%xmm13, %%xmm13, %%xmm13\n\tvpxor %%xmm14, %%xmm14, %%xmm14" ::: "xmm13", "xmm14");
#define D(i) "%{vex%} vpdpbusd %%ymm14, %%ymm13, %%ymm" #i "\n\t"
  for (long i = 0; i < iters; i++) __asm__ volatile(R12(D) ::: "memory");
#undef D
}
static int cpu_avxvnni(void) {  /* cpuid leaf 7 subleaf 1, EAX bit 4 (GCC 12's __builtin_cpu_supports misses it) */
  unsigned a, b, c, d;
  return __get_cpuid_count(7, 1, &a, &b, &c, &d) && ((a >> 4) & 1);
}
static int peak_available(peak_kind k) {
  __builtin_cpu_init();
  if (k == PK_VNNI256) return __builtin_cpu_supports("avx2") && cpu_avxvnni();
  if (k == PK_VNNI512) return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vnni");
  if (k == PK_FMA512) return __builtin_cpu_supports("avx512f");
  return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
}
static double peak_gmacs(peak_kind k) {  /* best of 50 runs; 0 if this CPU lacks it */
  static const int macs[PK_COUNT] = {16 * 64, 16 * 16, 12 * 32, 12 * 8, 12 * 16, 12 * 32};  /* per loop iteration */
  if (!peak_available(k)) return 0;
  const long iters = 200000;
  double t = 1e30;
  for (int r = 0; r < 50; r++) {
    double t0 = now();
    if (k == PK_VNNI512 || k == PK_FMA512) peak_loop512(k == PK_FMA512, iters);
    else if (k == PK_VNNI256) peak_loop_vnni256(iters);
    else peak_loop256(k, iters);
    double d = now() - t0;
    t = d < t ? d : t;
  }
  return (double)iters * macs[k] / t * 1e-9;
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
  double median, best, cpu;  /* seconds per frame; cpu: median thread CPU time per frame */
} result;

static result time_job(const job *j, int H, int band, int reps) {
  const int nb = (H + band - 1) / band;
  double *tb = xaligned(sizeof *tb * (size_t)nb * reps), *frame = xaligned(sizeof *frame * reps);
  double *cpu = xaligned(sizeof *cpu * reps);
  run_job(j, 0, H);  /* warm-up */
  for (int r = 0; r < reps; r++) {
    frame[r] = 0;
    const double c0 = cpu_now();
    for (int b = 0; b < nb; b++) {
      const int oy1 = (b + 1) * band < H ? (b + 1) * band : H;
      double t0 = now();
      run_job(j, b * band, oy1);
      tb[(size_t)b * reps + r] = now() - t0;
      frame[r] += tb[(size_t)b * reps + r];
    }
    cpu[r] = cpu_now() - c0;
  }
  result res = {0, 0, 0};
  res.cpu = median(cpu, reps);
  res.median = median(frame, reps);
  for (int b = 0; b < nb; b++) {
    double m = 1e30;
    for (int r = 0; r < reps; r++) m = tb[(size_t)b * reps + r] < m ? tb[(size_t)b * reps + r] : m;
    res.best += m;
  }
  free(tb), free(frame), free(cpu);
  return res;
}

static double peaks[PK_COUNT];  /* peak_kind order; 0: not measured */

/* The same-run peak that a variant's instructions reach. */
static double peak_of(const char *dtype, const char *variant) {
#ifdef PEAK_X86
  if (!strcmp(variant, "avxvnni")) return peaks[PK_VNNI256];
  const int z = !strcmp(variant, "avx512vnni") || !strcmp(variant, "avx512f");
  if (!strcmp(variant, "avx2") || z) return peaks[dtype[0] == 's' ? (z ? PK_VNNI512 : PK_S8_AVX2) : z ? PK_FMA512 : PK_FMA256];
#endif
  (void)dtype, (void)variant;
  return 0;
}

static void print_row(const char *dtype, const char *variant, int cin, int cout, double macs, result r,
                      double ref_gmacs) {
  const double gm = macs / r.median * 1e-9, gb = macs / r.best * 1e-9, gc = r.cpu > 0 ? macs / r.cpu * 1e-9 : 0;
  const double peak = peak_of(dtype, variant);
  printf("| %-4s | %-10s | %3d -> %-3d | %8.2f | %8.2f | %8.2f | %8.2f | %8.2f |", dtype, variant, cin, cout,
         r.median * 1e3, r.cpu * 1e3, gm, gc, gb);
  if (peak > 0) printf(" %5.1f%% | %5.1f%% |", 100 * gc / peak, 100 * gb / peak);
  else printf("     -  |     -  |");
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
  result res = {t[n / 2] * H / band, t[0] * H / band, 0};
  return res;
}

int main(int argc, char **argv) {
  int W = 1280, H = 720, reps = 15, do_ref = 1, band = 16, do_float = 1;
  const char *shapes = "16,21,32,43";
  for (int i = 1; i < argc; i++) {
    if (!strcmp(argv[i], "--size") && i + 1 < argc && sscanf(argv[i + 1], "%dx%d", &W, &H) == 2) i++;
    else if (!strcmp(argv[i], "--reps") && i + 1 < argc) reps = atoi(argv[++i]);
    else if (!strcmp(argv[i], "--band") && i + 1 < argc) band = atoi(argv[++i]);
    else if (!strcmp(argv[i], "--shapes") && i + 1 < argc) shapes = argv[++i];
    else if (!strcmp(argv[i], "--no-ref")) do_ref = 0;
    else if (!strcmp(argv[i], "--int8")) do_float = 0;
    else {
      fprintf(stderr, "usage: %s [--size WxH] [--reps N] [--shapes 16,32,14:32] [--band R] [--no-ref] [--int8]\n", argv[0]);
      return 2;
    }
  }
  if (reps < 1) reps = 1;
  if (band < 1 || band > H) band = H;
  const int ref_band = H < 72 ? H : 72;
#ifdef PEAK_X86
  for (int k = 0; k < PK_COUNT; k++) peaks[k] = peak_gmacs((peak_kind)k);
  printf("register-only peaks, 1 thread (best of 50; 0 = not on this CPU): int8 vpdpbusd zmm %.1f, "
         "int8 vpmaddubsw+vpmaddwd+vpaddd ymm %.1f, fp32 vfmadd zmm %.1f, fp32 vfmadd ymm %.1f GMAC/s; "
         "int16 vpmaddwd+vpaddd ymm (the avx2 kernel's instructions) %.1f, int8 vpdpbusd ymm (AVX-VNNI) %.1f\n",
         peaks[PK_VNNI512], peaks[PK_S8_AVX2], peaks[PK_FMA512], peaks[PK_FMA256], peaks[PK_MADD16], peaks[PK_VNNI256]);
#endif
  printf("int8 tier of this build: %s (best of the variants below)\n", fv_conv_isa_name(fv_conv2d_s8_best_isa()));
  printf("3x3 conv, stride 1, pad 1, %dx%d, 1 thread, %d repeats, bands of %d rows (reference: one %d-row band, "
         "scaled)\n\n",
         W, H, reps, band, ref_band);
  printf("| type | variant    | channels   | ms (med) | CPU ms (med) | GMAC/s median | GMAC/s CPU | GMAC/s best "
         "| CPU/peak | best/peak | median vs ref |\n");
  printf("|------|------------|------------|----------|----------|----------|----------|----------|--------|--------|"
         "----------|\n");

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

    if (!do_float) continue;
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
  printf("\nregister-only peaks after: int8 zmm %.1f, int8 ymm %.1f GMAC/s (before: %.1f, %.1f)\n",
         peak_gmacs(PK_VNNI512), peak_gmacs(PK_S8_AVX2), peaks[PK_VNNI512], peaks[PK_S8_AVX2]);
#endif
  return 0;
}
