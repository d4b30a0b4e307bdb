/* Board profiles (boards/<name>.mk) into fv_board. */
#include <errno.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "boards.h"

static const char *skip_space(const char *s) {
  while (*s == ' ' || *s == '\t') s++;
  return s;
}

/* Copies [s, e) with the surrounding blanks removed. */
static void copy_trimmed(char *dst, size_t cap, const char *s, const char *e) {
  s = skip_space(s);
  while (e > s && (e[-1] == ' ' || e[-1] == '\t' || e[-1] == '\r')) e--;
  size_t n = (size_t)(e - s) < cap - 1 ? (size_t)(e - s) : cap - 1;
  memcpy(dst, s, n);
  dst[n] = 0;
}

static int parse_int(const char *v, int lo, int hi, int *out) {
  char *end;
  errno = 0;
  long x = strtol(v, &end, 10);
  if (end == v || *skip_space(end) || errno || x < lo || x > hi) return -1;
  *out = (int)x;
  return 0;
}

fv_status fv_board_parse(const char *text, const char *name, const char *what, fv_board *b, fv_error *err) {
  static const char *const keys[] = {"BOARD_DESC", "BOARD_ARCH", "BOARD_CORES", "BOARD_L1D_KB", "BOARD_L2_KB",
                                     "BOARD_L3_KB", "BOARD_DOTPROD", "BOARD_FP16", "BOARD_CLOCK_MHZ", "BOARD_CFLAGS"};
  enum { NKEYS = sizeof keys / sizeof keys[0] };
  int seen[NKEYS] = {0};
  memset(b, 0, sizeof *b);
  snprintf(b->name, sizeof b->name, "%s", name);
  int line_no = 0;
  for (const char *line = text; line && *line; line = strchr(line, '\n') ? strchr(line, '\n') + 1 : NULL) {
    line_no++;
    const char *eol = strchr(line, '\n');
    if (!eol) eol = line + strlen(line);
    const char *s = skip_space(line);
    if (*s == '#' || s >= eol) continue;
    /* KEY, then :=, ?= or = */
    const char *k = s;
    while (s < eol && (*s == '_' || (*s >= 'A' && *s <= 'Z') || (*s >= '0' && *s <= '9'))) s++;
    const char *ke = s;
    s = skip_space(s);
    if (s < eol && (*s == ':' || *s == '?')) s++;
    if (s >= eol || *s != '=' || ke == k) continue;  /* not an assignment: rules, conditionals */
    s++;
    /* make comments start at '#' (the values here never contain one) */
    const char *ve = memchr(s, '#', (size_t)(eol - s));
    if (!ve) ve = eol;
    char key[64], value[sizeof b->cflags + 1];
    copy_trimmed(key, sizeof key, k, ke);
    copy_trimmed(value, sizeof value, s, ve);
    int idx = -1;
    for (int i = 0; i < NKEYS; i++)
      if (!strcmp(key, keys[i])) idx = i;
    if (idx < 0) continue;
    /* the longest field holds sizeof b->cflags - 1 characters */
    size_t cap = idx == 0 ? sizeof b->desc : idx == 1 ? sizeof b->arch : idx == 9 ? sizeof b->cflags : sizeof value;
    if (strlen(value) >= cap) return fv_fail(err, FV_ERR_FORMAT, "%s:%d: %s: value too long", what, line_no, key);
    int bad = 0;
    switch (idx) {
    case 0: copy_trimmed(b->desc, sizeof b->desc, s, ve); break;
    case 1: copy_trimmed(b->arch, sizeof b->arch, s, ve); bad = !value[0]; break;
    case 2: bad = parse_int(value, 1, 1024, &b->cores); break;
    case 3: bad = parse_int(value, 1, 1 << 20, &b->l1d_kb); break;
    case 4: bad = parse_int(value, 1, 1 << 20, &b->l2_kb); break;
    case 5: bad = parse_int(value, 0, 1 << 22, &b->l3_kb); break;
    case 6: bad = parse_int(value, 0, 1, &b->dotprod); break;
    case 7: bad = parse_int(value, 0, 1, &b->fp16); break;
    case 8: bad = parse_int(value, 1, 100000, &b->clock_mhz); break;
    case 9: copy_trimmed(b->cflags, sizeof b->cflags, s, ve); break;
    }
    if (bad)
      return fv_fail(err, FV_ERR_FORMAT, "%s:%d: %s := '%s' is not a valid value", what, line_no, key, value);
    seen[idx] = 1;
  }
  for (int i = 0; i < NKEYS; i++)
    if (!seen[i]) return fv_fail(err, FV_ERR_FORMAT, "%s: %s is missing", what, keys[i]);
  return FV_OK;
}

/* -march values by tier (GCC 12's names); AVX2 implies FMA and F16C in each. */
static const char *const march_avx512[] = {"skylake-avx512", "cascadelake", "cooperlake", "cannonlake", "icelake-client",
                                           "icelake-server", "tigerlake", "rocketlake", "sapphirerapids", "graniterapids",
                                           "emeraldrapids", "knl", "knm", "znver4", "znver5", "x86-64-v4"};
static const char *const march_avxvnni[] = {"alderlake", "raptorlake", "meteorlake", "sierraforest", "grandridge"};
static const char *const march_avx2[] = {"haswell", "broadwell", "skylake", "znver1", "znver2", "znver3", "bdver4", "x86-64-v3"};
static const char *const march_sse[] = {"x86-64", "x86-64-v2", "core2", "nehalem", "westmere", "sandybridge",
                                        "ivybridge", "silvermont", "goldmont", "btver1", "btver2", "bdver1", "bdver2",
                                        "bdver3"};

static int in_list(const char *v, size_t n, const char *const *list, size_t count) {
  for (size_t i = 0; i < count; i++)
    if (strlen(list[i]) == n && !strncmp(v, list[i], n)) return 1;
  return 0;
}
#define IN(v, n, list) in_list(v, n, list, sizeof list / sizeof list[0])

fv_x86_tier fv_board_x86_tier(const fv_board *b) {
  fv_x86_tier t = FV_X86_HOST;
  for (const char *s = b->cflags; *s;) {
    s = skip_space(s);
    size_t n = strcspn(s, " \t");
    if (n > 7 && !strncmp(s, "-march=", 7)) {
      const char *v = s + 7;
      const size_t m = n - 7;
      t = IN(v, m, march_avx512)    ? FV_X86_AVX512
          : IN(v, m, march_avxvnni) ? FV_X86_AVXVNNI
          : IN(v, m, march_avx2)    ? FV_X86_AVX2
          : IN(v, m, march_sse)     ? FV_X86_SSE
                                    : FV_X86_HOST;
    } else if (n == 12 && !strncmp(s, "-mno-avx512f", n) && t == FV_X86_AVX512) {
      t = FV_X86_AVX2;
    } else if (n == 9 && !strncmp(s, "-mavxvnni", n) && t == FV_X86_AVX2) {
      t = FV_X86_AVXVNNI;
    } else if (n == 12 && !strncmp(s, "-mno-avxvnni", n) && t == FV_X86_AVXVNNI) {
      t = FV_X86_AVX2;
    } else if (t != FV_X86_HOST && n == 9 && !strncmp(s, "-mno-avx2", n) && t > FV_X86_SSE) {
      t = FV_X86_SSE;
    }
    s += n;
  }
  return t;
}

static char *read_text(const char *path) {
  FILE *f = fopen(path, "rb");
  if (!f) return NULL;
  size_t cap = 4096, len = 0;
  char *buf = malloc(cap);
  while (buf) {
    size_t got = fread(buf + len, 1, cap - 1 - len, f);
    len += got;
    if (len < cap - 1) break;
    char *nb = cap < (1u << 20) ? realloc(buf, cap * 2) : NULL;
    if (!nb) { free(buf); buf = NULL; break; }
    buf = nb, cap *= 2;
  }
  fclose(f);
  if (buf) buf[len] = 0;
  return buf;
}

static int valid_name(const char *s) {
  if (!*s || strlen(s) >= 64) return 0;
  for (; *s; s++)
    if (!((*s >= 'a' && *s <= 'z') || (*s >= 'A' && *s <= 'Z') || (*s >= '0' && *s <= '9') || *s == '_' || *s == '-'))
      return 0;
  return 1;
}

static fv_status load_path(const char *path, const char *name, fv_board *b, fv_error *err) {
  char *text = read_text(path);
  if (!text) return fv_fail(err, FV_ERR_IO, "%s: cannot read board profile: %s", path, strerror(errno));
  fv_status st = fv_board_parse(text, name, path, b, err);
  free(text);
  return st;
}

int fv_find_repo_file(const char *rel, char *path, size_t size) {
  if ((size_t)snprintf(path, size, "%s", rel) < size && access(path, R_OK) == 0) return 1;
  /* next to the binary: walk up from its directory */
  char exe[PATH_MAX];
  ssize_t n = readlink("/proc/self/exe", exe, sizeof exe - 1);
  if (n <= 0) return 0;
  exe[n] = 0;
  for (int up = 0; up < 5; up++) {
    char *slash = strrchr(exe, '/');
    if (!slash) break;
    *slash = 0;
    if ((size_t)snprintf(path, size, "%s/%s", exe, rel) >= size) break;
    if (access(path, R_OK) == 0) return 1;
  }
  return 0;
}

fv_status fv_board_load(const char *name, fv_board *b, fv_error *err) {
  size_t len = strlen(name);
  if (len > 3 && !strcmp(name + len - 3, ".mk")) {
    const char *base = strrchr(name, '/') ? strrchr(name, '/') + 1 : name;
    char stem[64];
    snprintf(stem, sizeof stem, "%.*s", (int)(strlen(base) - 3), base);
    return load_path(name, stem, b, err);
  }
  if (!valid_name(name)) return fv_fail(err, FV_ERR_ARG, "board '%s': not a board name", name);
  char path[PATH_MAX + 80];
  const char *env = getenv("FOVEA_BOARDS");
  if (env && *env) {
    snprintf(path, sizeof path, "%s/%s.mk", env, name);
    if (access(path, R_OK) == 0) return load_path(path, name, b, err);
  }
  char rel[80];
  snprintf(rel, sizeof rel, "boards/%s.mk", name);
  if (fv_find_repo_file(rel, path, sizeof path)) return load_path(path, name, b, err);
  return fv_fail(err, FV_ERR_IO, "board '%s': no boards/%s.mk (looked in $FOVEA_BOARDS, ./boards and above the binary)",
                 name, name);
}

/* The best x86 variant (of this CPU) capped at the board's tier: a board built
 * with -march=haswell runs avx2, not this host's AVX-512 variant. */
static fv_conv_isa x86_capped(const fv_board *b, fv_conv_isa isa, int (*available)(fv_conv_isa)) {
  const fv_x86_tier t = b ? fv_board_x86_tier(b) : FV_X86_HOST;
  if (t == FV_X86_HOST) return isa;
  if ((isa == FV_ISA_AVX512F || isa == FV_ISA_AVX512VNNI) && t < FV_X86_AVX512)
    isa = isa == FV_ISA_AVX512VNNI && t == FV_X86_AVXVNNI && available(FV_ISA_AVXVNNI) ? FV_ISA_AVXVNNI
          : available(FV_ISA_AVX2) ? FV_ISA_AVX2 : FV_ISA_REF;
  if (isa == FV_ISA_AVXVNNI && t < FV_X86_AVXVNNI) isa = available(FV_ISA_AVX2) ? FV_ISA_AVX2 : FV_ISA_REF;
  return isa == FV_ISA_AVX2 && t < FV_X86_AVX2 ? FV_ISA_REF : isa;
}

/* The int8 convolution variant a board runs (the host: the best this CPU has). */
fv_conv_isa fv_board_s8_isa(const fv_board *b) {
  if (!b || !strcmp(b->arch, "x86_64")) return x86_capped(b, fv_conv2d_s8_best_isa(), fv_conv2d_s8_isa_available);
  return b->dotprod ? FV_ISA_NEONDOT : FV_ISA_NEON;
}

fv_conv_isa fv_board_f32_isa(const fv_board *b) {
  if (!b || !strcmp(b->arch, "x86_64")) return x86_capped(b, fv_conv2d_f32_best_isa(), fv_conv2d_f32_isa_available);
  return FV_ISA_NEON;
}

/* fp16 (binary16 storage, fp32 arithmetic): neonfp16 needs only the FCVTL/FCVTN
 * conversions, which every AArch64 core has; ARMv7 boards build without
 * __fp16, so they run the scalar REF variant. */
fv_conv_isa fv_board_f16_isa(const fv_board *b) {
  if (!b || !strcmp(b->arch, "x86_64")) return x86_capped(b, fv_conv2d_f16_best_isa(), fv_conv2d_f16_isa_available);
  return !strcmp(b->arch, "aarch64") ? FV_ISA_NEONFP16 : FV_ISA_REF;
}

/* The elementwise kernels' variant for a board (ukernels.h): on x86 the widest
 * this CPU runs (the host board builds with -march=native), NEON on Arm;
 * "scalar", the portable tier, where there is none (the entry points whose
 * portable form is the reference are then called by their _ref name). */
const char *fv_board_uk_isa(const fv_board *b) {
  if (b && strcmp(b->arch, "x86_64")) return "neon";
  const fv_x86_tier t = b ? fv_board_x86_tier(b) : FV_X86_HOST;
  if (__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512vl") &&
      (t == FV_X86_HOST || t == FV_X86_AVX512))
    return "avx512";
  return __builtin_cpu_supports("avx2") && t != FV_X86_SSE ? "avx2" : "scalar";
}
