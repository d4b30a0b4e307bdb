/* Which kernel ISAs this build and this CPU run, printed for the test log
 * (tests/run.sh shows the "isa:" lines of the host builds), and the tiers
 * documented in docs/kernels.md and docs/bench.md that this CPU cannot run.
 *
 * Compile-time dispatch (runtime/kernels/ukernels.h): an <op>_<isa> ukernel
 * whose guard fails at build time is the portable code, so test_ukernels runs
 * real avx2/avx512/neon code exactly for the variants this build compiled.
 * The convolutions check the CPU too (fv_conv2d_*_isa_available), and
 * test_conv_kernels runs every available one, skipping the rest.
 *
 * Asserts: the convolution variants available are exactly those compiled in
 * that this CPU has (avxvnni: cpuid, whatever the build); a build with
 * __AVX2__ (boards/host-avx2.mk) runs the AVX2 int8 and (with F16C) f16
 * convolutions, so the AVX2 tier is tested on every x86 machine whatever its
 * best tier is. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "../../runtime/kernels/conv2d_s8.h"

#if defined(__x86_64__) || defined(__i386__)
#include <cpuid.h>
#define X86 1
static int cpu(const char *f) {
  if (!strcmp(f, "avxvnni")) {  /* leaf 7 subleaf 1, EAX bit 4: GCC 12's __builtin_cpu_supports answers 0 */
    unsigned a, b, c, d;
    return __get_cpuid_count(7, 1, &a, &b, &c, &d) && ((a >> 4) & 1);
  }
  /* __builtin_cpu_supports takes only literals: the features this file asks about */
  if (!strcmp(f, "avx2")) return __builtin_cpu_supports("avx2");
  if (!strcmp(f, "fma")) return __builtin_cpu_supports("fma");
  if (!strcmp(f, "f16c")) return __builtin_cpu_supports("f16c");
  if (!strcmp(f, "avx512f")) return __builtin_cpu_supports("avx512f");
  if (!strcmp(f, "avx512bw")) return __builtin_cpu_supports("avx512bw");
  if (!strcmp(f, "avx512vl")) return __builtin_cpu_supports("avx512vl");
  if (!strcmp(f, "avx512vbmi")) return __builtin_cpu_supports("avx512vbmi");
  if (!strcmp(f, "avx512vnni")) return __builtin_cpu_supports("avx512vnni");
  return 0;
}
#else
#define X86 0
#endif

/* What this build compiled real code for (the guards of the kernel files). */
#if defined(__AVX2__)
#define HAVE_UK_AVX2 1
#else
#define HAVE_UK_AVX2 0
#endif
#if defined(__AVX512F__) && defined(__AVX512BW__) && defined(__AVX512VL__)
#define HAVE_UK_AVX512 1
#else
#define HAVE_UK_AVX512 0
#endif
#if defined(__AVX512VBMI__)
#define HAVE_UK_VBMI HAVE_UK_AVX512
#else
#define HAVE_UK_VBMI 0
#endif
#if defined(__AVXVNNI__) && defined(__AVX2__)
#define HAVE_CONV_AVXVNNI 1  /* conv2d_s8_avxvnni.c's guard */
#else
#define HAVE_CONV_AVXVNNI 0
#endif
#if defined(__ARM_NEON)
#define HAVE_UK_NEON 1
#else
#define HAVE_UK_NEON 0
#endif

static const struct {
  fv_conv_isa isa;
  const char *name;
} isas[] = {{FV_ISA_REF, "ref"},       {FV_ISA_AVX2, "avx2"},         {FV_ISA_AVXVNNI, "avxvnni"},
            {FV_ISA_AVX512VNNI, "avx512vnni"},
            {FV_ISA_AVX512F, "avx512f"}, {FV_ISA_NEON, "neon"},       {FV_ISA_NEONDOT, "neondot"},
            {FV_ISA_NEONFP16, "neonfp16"}};
#define NISA (sizeof isas / sizeof isas[0])

static void list(char *buf, size_t n, int (*avail)(fv_conv_isa)) {
  buf[0] = 0;
  for (size_t i = 0; i < NISA; i++)
    if (avail(isas[i].isa)) snprintf(buf + strlen(buf), n - strlen(buf), " %s", isas[i].name);
}

static void test_report(void **state) {
  (void)state;
  char s8[128], f32[128], f16[128];
  list(s8, sizeof s8, fv_conv2d_s8_isa_available);
  list(f32, sizeof f32, fv_conv2d_f32_isa_available);
  list(f16, sizeof f16, fv_conv2d_f16_isa_available);
#if X86
  static const char *const feats[] = {"avx2",     "fma",      "f16c",       "avxvnni",
                                      "avx512f",  "avx512bw", "avx512vl",   "avx512vbmi", "avx512vnni"};
  char has[160] = "", lacks[160] = "";
  for (size_t i = 0; i < sizeof feats / sizeof feats[0]; i++) {
    char *b = cpu(feats[i]) ? has : lacks;
    snprintf(b + strlen(b), 160 - strlen(b), " %s", feats[i]);
  }
  printf("isa: cpu has:%s; lacks:%s\n", has[0] ? has : " -", lacks[0] ? lacks : " -");
#endif
  printf("isa: ukernels executed by test_ukernels: portable%s%s%s%s (the other variants ran the portable code)\n",
         HAVE_UK_AVX2 ? " avx2" : "", HAVE_UK_AVX512 ? " avx512" : "", HAVE_UK_VBMI ? " avx512vbmi(lut)" : "",
         HAVE_UK_NEON ? " neon" : "");
  printf("isa: convolutions executed by test_conv_kernels: int8%s; f32%s; f16%s\n", s8, f32, f16);
#if X86
  /* the documented tiers (docs/kernels.md, docs/bench.md) this CPU cannot run, whatever the build */
  char cannot[768] = "";
  if (!cpu("avx2") || !cpu("fma"))
    snprintf(cannot + strlen(cannot), sizeof cannot - strlen(cannot), " avx2 (int8 avx2 convolution, the avx2 ukernels; bench avx2-fma rows);");
  if (!cpu("f16c")) snprintf(cannot + strlen(cannot), sizeof cannot - strlen(cannot), " f16c (f16 avx2 convolution);");
  if (!cpu("avx2") || !cpu("avxvnni"))
    snprintf(cannot + strlen(cannot), sizeof cannot - strlen(cannot), " avxvnni (int8 avxvnni convolution: docs/kernels.md AVX-VNNI table);");
  if (!(cpu("avx512f") && cpu("avx512bw") && cpu("avx512vl")))
    snprintf(cannot + strlen(cannot), sizeof cannot - strlen(cannot),
             " avx512 (f32/f16 avx512f convolutions, avx512 ukernels; bench avx512-fma rows, docs/report.md fp16 times);");
  if (!cpu("avx512vnni"))
    snprintf(cannot + strlen(cannot), sizeof cannot - strlen(cannot),
             " avx512vnni (int8 avx512vnni convolution: docs/kernels.md GMAC/s and per-frame tables, bench avx512-vnni rows, docs/report.md int8 times);");
  if (!cpu("avx512vbmi")) snprintf(cannot + strlen(cannot), sizeof cannot - strlen(cannot), " avx512vbmi (the avx512 table lookups);");
  printf("isa: documented x86 tiers this CPU cannot run:%s\n", cannot[0] ? cannot : " none");
  if (cpu("avx2") && cpu("avxvnni") && !HAVE_CONV_AVXVNNI)
    printf("isa: this CPU has avxvnni, this build compiled the int8 avxvnni convolution out (its board's -march)\n");
  printf("isa: Arm tiers (neon, neondot, neonfp16) run under qemu-user in the a76/a53/armv7 suites\n");
#endif
}

/* available == compiled in and the CPU has it (for the variants whose guard
 * this file can state); the AVX2 tier runs wherever the build targets it. */
static void test_available_is_compiled_and_supported(void **state) {
  (void)state;
  assert_true(fv_conv2d_s8_isa_available(FV_ISA_REF));
  assert_true(fv_conv2d_f32_isa_available(FV_ISA_REF));
  assert_true(fv_conv2d_f16_isa_available(FV_ISA_REF));
#if X86
  assert_int_equal(fv_conv2d_s8_isa_available(FV_ISA_AVX2), HAVE_UK_AVX2 && cpu("avx2"));
#if defined(__F16C__)
  assert_int_equal(fv_conv2d_f16_isa_available(FV_ISA_AVX2), HAVE_UK_AVX2 && cpu("avx2") && cpu("f16c"));
#endif
#if defined(__AVX2__)
  /* the build targets AVX2 and the binary runs, so the CPU has it: the tier is tested */
  assert_true(fv_conv2d_s8_isa_available(FV_ISA_AVX2));
#endif
#if defined(__AVX512VNNI__) && HAVE_UK_AVX512
  assert_true(fv_conv2d_s8_isa_available(FV_ISA_AVX512VNNI));
#endif
  assert_int_equal(fv_conv2d_s8_isa_available(FV_ISA_AVXVNNI), HAVE_CONV_AVXVNNI && cpu("avx2") && cpu("avxvnni"));
  assert_false(fv_conv2d_s8_isa_available(FV_ISA_NEON));
  assert_false(fv_conv2d_s8_isa_available(FV_ISA_NEONDOT));
#else
  assert_false(fv_conv2d_s8_isa_available(FV_ISA_AVX2));
  assert_false(fv_conv2d_s8_isa_available(FV_ISA_AVX512VNNI));
  assert_false(fv_conv2d_s8_isa_available(FV_ISA_AVXVNNI));
#if defined(__ARM_NEON)
  assert_true(fv_conv2d_s8_isa_available(FV_ISA_NEON));
#endif
#if defined(__ARM_FEATURE_DOTPROD)
  assert_true(fv_conv2d_s8_isa_available(FV_ISA_NEONDOT));
#endif
#endif
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_report),
      cmocka_unit_test(test_available_is_compiled_and_supported),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
