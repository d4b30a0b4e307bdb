/* int8 max pooling at 1280x720, one thread: the reference (fv_pool2d_s8_ref)
 * against every variant of the general ukernel (fv_maxpool_s8_<isa>) compiled
 * for this machine.  `BENCH_PROG=pool_bench bench/kernels/run.sh` builds and runs it per x86 tier.
 *
 *   pool_bench [--size WxH] [--channels C] [--window K] [--stride S] [--pad P] [--reps N]
 *
 * Default: DeepFocus's MaxPool (3x3, stride 1, pad 1, 1 channel).  Per variant,
 * the medians over repeats of the frame's wall time and of the thread's CPU
 * time (CLOCK_THREAD_CPUTIME_ID: preemption on this shared machine excluded).
 * Each variant's output is checked against the reference first. */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "../../runtime/kernels/ukernels.h"
#include "bench_time.h"

static void *xmalloc(size_t n) {
  void *p = malloc(n ? n : 1);
  if (!p) {
    fprintf(stderr, "pool_bench: out of memory (%zu bytes)\n", n);
    exit(1);
  }
  return p;
}

typedef void maxpool_fn(const fv_pool2d_params *, const int8_t *, int8_t *, int, int);

static void ref_whole(const fv_pool2d_params *p, const int8_t *x, int8_t *y, int r0, int r1) {
  (void)r0, (void)r1;
  fv_pool2d_s8_ref(p, 0, NULL, 0, x, y);
}

/* the variants and whether this build and CPU run their own code (else the scalar one) */
static int runs_own(const char *name) {
#if defined(__x86_64__)
  if (!strcmp(name, "avx2")) {
#if defined(__AVX2__)
    return __builtin_cpu_supports("avx2");
#endif
  }
  if (!strcmp(name, "avx512")) {
#if defined(__AVX512F__) && defined(__AVX512BW__) && defined(__AVX512VL__)
    return __builtin_cpu_supports("avx512bw");
#endif
  }
#endif
#if defined(__ARM_NEON)
  if (!strcmp(name, "neon")) return 1;
#endif
  return !strcmp(name, "ref") || !strcmp(name, "scalar");
}

static void time_variant(const char *name, maxpool_fn *f, const fv_pool2d_params *p, const int8_t *x, int8_t *y,
                         const int8_t *want, int reps, double ref_cpu) {
  const size_t ny = (size_t)p->c * p->out_h * p->out_w;
  memset(y, 0x5a, ny);
  f(p, x, y, 0, p->c * p->out_h);
  if (want && memcmp(y, want, ny)) {
    fprintf(stderr, "pool_bench: %s differs from the reference\n", name);
    exit(1);
  }
  double *wall = xmalloc(sizeof(double) * (size_t)reps), *cpu = xmalloc(sizeof(double) * (size_t)reps);
  for (int r = 0; r < reps; r++) {
    const double w0 = clock_s(CLOCK_MONOTONIC), c0 = clock_s(CLOCK_THREAD_CPUTIME_ID);
    f(p, x, y, 0, p->c * p->out_h);
    cpu[r] = clock_s(CLOCK_THREAD_CPUTIME_ID) - c0;
    wall[r] = clock_s(CLOCK_MONOTONIC) - w0;
  }
  qsort(wall, (size_t)reps, sizeof *wall, cmp_double);
  qsort(cpu, (size_t)reps, sizeof *cpu, cmp_double);
  const double c = cpu[reps / 2];
  printf("| %-8s | %9.3f | %9.3f | %8.1fx |\n", name, 1e3 * wall[reps / 2], 1e3 * c, ref_cpu > 0 ? ref_cpu / c : 1.0);
  free(wall), free(cpu);
}

static double ref_cpu_ms(const fv_pool2d_params *p, const int8_t *x, int8_t *y, int reps) {
  double *cpu = xmalloc(sizeof(double) * (size_t)reps);
  for (int r = 0; r < reps; r++) {
    const double c0 = clock_s(CLOCK_THREAD_CPUTIME_ID);
    fv_pool2d_s8_ref(p, 0, NULL, 0, x, y);
    cpu[r] = clock_s(CLOCK_THREAD_CPUTIME_ID) - c0;
  }
  qsort(cpu, (size_t)reps, sizeof *cpu, cmp_double);
  const double c = cpu[reps / 2];
  free(cpu);
  return c;
}

int main(int argc, char **argv) {
  int w = 1280, h = 720, c = 1, k = 3, s = 1, pad = 1, reps = 9;
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!strcmp(argv[i], "--size") && sscanf(argv[i + 1], "%dx%d", &w, &h) == 2) continue;
    if (!strcmp(argv[i], "--channels")) c = atoi(argv[i + 1]);
    else if (!strcmp(argv[i], "--window")) k = atoi(argv[i + 1]);
    else if (!strcmp(argv[i], "--stride")) s = atoi(argv[i + 1]);
    else if (!strcmp(argv[i], "--pad")) pad = atoi(argv[i + 1]);
    else if (!strcmp(argv[i], "--reps")) reps = atoi(argv[i + 1]);
    else {
      fprintf(stderr, "pool_bench: unknown argument %s\n", argv[i]);
      return 2;
    }
  }
  if (w < 1 || h < 1 || c < 1 || k < 1 || s < 1 || pad < 0 || pad >= k || reps < 1 || w + 2 * pad < k || h + 2 * pad < k) {
    fprintf(stderr, "pool_bench: bad shape\n");
    return 2;
  }
  const int out_h = (h + 2 * pad - k) / s + 1, out_w = (w + 2 * pad - k) / s + 1;
  const fv_pool2d_params p = {FV_POOL_MAX, c, h, w, out_h, out_w, k, k, s, s, pad, pad, 0};
  const size_t nx = (size_t)c * h * w, ny = (size_t)c * out_h * out_w;
  int8_t *x = xmalloc(nx), *y = xmalloc(ny), *want = xmalloc(ny);
  uint32_t st = 12345;
  for (size_t i = 0; i < nx; i++) st = st * 1664525u + 1013904223u, x[i] = (int8_t)(st >> 24);
  fv_pool2d_s8_ref(&p, 0, NULL, 0, x, want);
  printf("int8 MaxPool %dx%d / %d pad %d, %d channel(s) at %dx%d, 1 thread, median of %d\n", k, k, s, pad, c, w, h, reps);
#if defined(__AVX512BW__)
  printf("build tier: avx512 (this build's best ukernel variant)\n");
#elif defined(__AVX2__)
  printf("build tier: avx2 (this build's best ukernel variant)\n");
#elif defined(__ARM_NEON)
  printf("build tier: neon\n");
#else
  printf("build tier: scalar\n");
#endif
  printf("\n| variant  |   wall ms |    CPU ms | vs ref CPU |\n|---|---|---|---|\n");
  const double ref_cpu = ref_cpu_ms(&p, x, y, reps);
  static const struct { const char *name; maxpool_fn *f; } variants[] = {
      {"ref", ref_whole},
      {"scalar", fv_maxpool_s8_scalar},
      {"avx2", fv_maxpool_s8_avx2},
      {"avx512", fv_maxpool_s8_avx512},
      {"neon", fv_maxpool_s8_neon},
  };
  for (size_t i = 0; i < sizeof variants / sizeof variants[0]; i++)
    if (runs_own(variants[i].name)) time_variant(variants[i].name, variants[i].f, &p, x, y, i ? want : NULL, reps, ref_cpu);
  free(x), free(y), free(want);
  return 0;
}
