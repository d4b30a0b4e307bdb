/* The clocks and the median the kernel benchmarks share (conv_bench.c,
 * fp_conv_bench.c, pool_bench.c).  A thread's CPU time excludes the time
 * other jobs hold its core, so it is the figure to compare on a busy host. */
#ifndef FV_BENCH_TIME_H
#define FV_BENCH_TIME_H

#include <stdlib.h>
#include <time.h>

static inline double clock_s(clockid_t c) {
  struct timespec t;
  clock_gettime(c, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}
static inline double now(void) { return clock_s(CLOCK_MONOTONIC); }
static inline double cpu_now(void) { return clock_s(CLOCK_THREAD_CPUTIME_ID); }

static inline int cmp_double(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

/* sorts v */
static inline double median(double *v, int n) {
  qsort(v, (size_t)n, sizeof *v, cmp_double);
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

#endif
