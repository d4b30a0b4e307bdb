/* The emitter's files: atomic writes, and the runtime sources a model needs
 * copied out of the binary (embedded.h). */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "embedded.h"

#include "emit.h"
#include "emit_internal.h"

/* The kernels of ukernels.h: <op>_<isa>.c of the board's variant, and
 * <op>_scalar.c where the op has a scalar tier of its own (scalar 1); the
 * others' portable form is their reference, a row of kernel_manifest. */
static const struct { unsigned family; const char *op; int scalar; } uk_files[] = {
    {K_UK_REQUANT, "requantize_s8", 0}, {K_UK_ADD, "add_s8", 1},         {K_UK_QUANT, "quantize_s8", 0},
    {K_UK_POOL | K_UK_POOL_ROWS, "maxpool2x2_s8", 1}, {K_UK_MAXPOOL, "maxpool_s8", 1},
    {K_UK_RESIZE | K_UK_RESIZE_ROWS, "resize2x_s8", 1},
    {K_UK_BINARY, "binary_f32", 1},
    {K_UK_SHUFFLE, "shuffle", 0}, {K_UK_SANITIZE, "sanitize_f32", 0},
};

/* The kernel manifest: each kernel family (enum family; a row may serve
 * several) with the sources under runtime/kernels/ it calls and the other
 * families it needs.  fp16.c is every model's (always_files). */
#define FV_MANIFEST_FILES 10  /* the most files one family lists */
static const struct {
  unsigned families, needs;
  const char *files[FV_MANIFEST_FILES];
} kernel_manifest[] = {
    {K_CONV_S8, 0, {"conv2d_s8_ref.c", "conv_geometry.h"}},
    {K_CONV_F32, K_UNARY_F32, {"conv2d_f32_ref.c", "conv_geometry.h"}},
    /* each dispatcher references every variant of its type; each compiles to nothing off its ISA */
    {K_CONV_VARIANTS, 0, {"conv2d_s8.h", "conv2d_s8_pack.c", "conv2d_s8_avx2.c", "conv2d_s8_avx512vnni.c", "conv2d_s8_neon.c",
                          "conv2d_s8_neondot.c", "conv2d_s8_avxvnni.c", "conv2d_s8_ymm_epilogue.h",
                          "conv2d_s8_vnni_repack.h"}},
    {K_CONV_S8_FAST, K_CONV_S8 | K_CONV_VARIANTS, {"conv2d_s8_dispatch.c"}},
    {K_CONV_F32_FAST | K_CONV_F16_FAST, K_CONV_F32 | K_CONV_S8 | K_CONV_VARIANTS,
     {"conv2d_f32_pack.c", "conv2d_f32_avx2.c", "conv2d_f32_avx512.c", "conv2d_f32_neon.c", "conv2d_f16_avx2.c",
      "conv2d_f16_avx512.c", "conv2d_f16_neonfp16.c"}},
    {K_POOL_F32, 0, {"pool2d_f32_ref.c"}},
    {K_POOL_S8, 0, {"pool2d_s8_ref.c"}},
    {K_RESIZE, 0, {"resize_f32_ref.c"}},
    {K_SHUFFLE | K_UK_SHUFFLE, 0, {"shuffle_ref.c"}},  /* ukernels: the portable form, and the other element sizes */
    {K_COPY, 0, {"copy_ref.c"}},
    {K_BINARY_F32, 0, {"binary_f32_ref.c"}},
    {K_UNARY_F32 | K_UK_BINARY, 0, {"unary_f32_ref.c"}},  /* ukernels: the portable unary form */
    {K_ELTWISE_S8 | K_UK_REQUANT, 0, {"eltwise_s8_ref.c"}},  /* ukernels: the portable requantize and lut */
    {K_QUANTIZE | K_UK_QUANT, 0, {"quantize_ref.c"}},  /* ukernels: the portable form */
    {K_FP16, K_QUANTIZE, {"convert_f16_ref.c"}},
    {K_UK_SANITIZE, 0, {"sanitize_f32_ref.c"}},  /* ukernels: the portable form */
    {K_UK_MAXPOOL, 0, {"maxpool_s8.h"}},  /* the driver every maxpool_s8_<isa>.c inlines */
    {K_SOFTMAX, 0, {"softmax_f32_ref.c", "softmax_f32.h"}},
    {K_KERNEL_APPLY, 0, {"kernel_apply.h", "kernel_apply_ref.c", "kernel_apply_s8_avx2.c", "kernel_apply_s8_neon.c",
                         "conv2d_s8.h", "conv2d_s8_ymm_epilogue.h"}},
    {K_UK_ANY, 0, {"ukernels.h"}},
};

static const char *const always_files[] = {
    "include/fovea/kernels.h", "include/fovea/fixedpoint.h", "include/fovea/fp16.h", "include/fovea/model.h",
    "include/fovea/status.h",  "runtime/fp16.c", "runtime/platform/npy_frame.c", "runtime/platform/npy_frame.h",
    "runtime/platform/plat_error.c",
};

const fv_embedded_file *fv_embedded_find(const char *path) {
  for (size_t i = 0; i < fv_embedded_count; i++)
    if (!strcmp(fv_embedded_files[i].path, path)) return &fv_embedded_files[i];
  return NULL;
}

fv_status fv_emit_make_dirs(const char *path, fv_error *err) {
  char buf[4096];
  snprintf(buf, sizeof buf, "%s", path);
  for (char *p = buf + 1; *p; p++)
    if (*p == '/') {
      *p = 0;
      if (mkdir(buf, 0777) && errno != EEXIST) return fv_fail(err, FV_ERR_IO, "%s: cannot create: %s", buf, strerror(errno));
      *p = '/';
    }
  if (mkdir(buf, 0777) && errno != EEXIST) return fv_fail(err, FV_ERR_IO, "%s: cannot create: %s", buf, strerror(errno));
  return FV_OK;
}

fv_status fv_emit_write_text(const char *dir, const char *name, const char *data, size_t size, fv_error *err) {
  char path[4096], tmp[4200];
  snprintf(path, sizeof path, "%s/%s", dir, name);
  char *slash = strrchr(path, '/');
  *slash = 0;
  fv_status st = fv_emit_make_dirs(path, err);
  *slash = '/';
  if (st) return st;
  snprintf(tmp, sizeof tmp, "%s.tmp", path);
  FILE *f = fopen(tmp, "wb");
  if (!f) return fv_fail(err, FV_ERR_IO, "%s: cannot create: %s", tmp, strerror(errno));
  int ok = fwrite(data, 1, size, f) == size;
  ok &= fclose(f) == 0;
  if (!ok || rename(tmp, path)) {
    remove(tmp);
    return fv_fail(err, FV_ERR_IO, "%s: write failed: %s", path, strerror(errno));
  }
  return FV_OK;
}

fv_status fv_emit_copy_embedded(const char *dir, const char *path, fv_error *err) {
  const fv_embedded_file *f = fv_embedded_find(path);
  if (!f) return fv_fail(err, FV_ERR_IO, "%s: not embedded in this fovea binary", path);
  /* runtime/kernels/x.c -> fovea/kernels/x.c; include/fovea/x.h -> fovea/include/fovea/x.h */
  char out[512];
  if (!strncmp(path, "include/", 8)) snprintf(out, sizeof out, "fovea/%s", path);
  else snprintf(out, sizeof out, "fovea/%s", strchr(path, '/') + 1);  /* runtime/, codegen/ */
  return fv_emit_write_text(dir, out, f->data, f->size, err);
}

/* Reads back a temporary file into memory (the emitter writes through FILE*). */
char *fv_emit_slurp(FILE *f, size_t *size) {
  if (!f || fflush(f) != 0 || ferror(f)) return NULL;  /* a write to the temporary failed (disk full) */
  long n = ftell(f);
  if (n < 0) return NULL;
  char *buf = malloc((size_t)n + 1);
  rewind(f);
  if (buf && fread(buf, 1, (size_t)n, f) != (size_t)n) {
    free(buf);
    return NULL;
  }
  *size = (size_t)n;
  return buf;
}

/* The families in `used` and every family they need (kernel_manifest). */
static unsigned with_needs(unsigned used) {
  for (unsigned before = 0; before != used;) {
    before = used;
    for (size_t i = 0; i < sizeof kernel_manifest / sizeof kernel_manifest[0]; i++)
      if (used & kernel_manifest[i].families) used |= kernel_manifest[i].needs;
  }
  return used;
}

/* Copies runtime/kernels/<file> unless copied already (copied: the names so far). */
static fv_status copy_kernel(const char *dir, const char *file, const char **copied, size_t *num_copied, fv_error *err) {
  for (size_t i = 0; i < *num_copied; i++)
    if (!strcmp(copied[i], file)) return FV_OK;
  copied[(*num_copied)++] = file;
  char path[128];
  snprintf(path, sizeof path, "runtime/kernels/%s", file);
  return fv_emit_copy_embedded(dir, path, err);
}

/* DIR/fovea/: the runtime sources of the kernel families the model calls. */
fv_status fv_emit_copy_runtime(const emitter *e, const char *dir, fv_error *err) {
  fv_status st = FV_OK;
  for (size_t i = 0; !st && i < sizeof always_files / sizeof always_files[0]; i++) st = fv_emit_copy_embedded(dir, always_files[i], err);
  const unsigned used = with_needs(e->used);
  const char *copied[sizeof kernel_manifest / sizeof kernel_manifest[0] * FV_MANIFEST_FILES];
  size_t num_copied = 0;
  for (size_t i = 0; i < sizeof kernel_manifest / sizeof kernel_manifest[0]; i++)
    for (int f = 0; !st && (used & kernel_manifest[i].families) && f < FV_MANIFEST_FILES && kernel_manifest[i].files[f]; f++)
      st = copy_kernel(dir, kernel_manifest[i].files[f], copied, &num_copied, err);
  for (size_t i = 0; !st && i < sizeof uk_files / sizeof uk_files[0]; i++) {
    if (!(e->used & uk_files[i].family)) continue;
    char path[128];
    snprintf(path, sizeof path, "runtime/kernels/%s_scalar.c", uk_files[i].op);
    if (uk_files[i].scalar) st = fv_emit_copy_embedded(dir, path, err);
    snprintf(path, sizeof path, "runtime/kernels/%s_%s.c", uk_files[i].op, e->uk_isa);
    if (!st && strcmp(e->uk_isa, "scalar")) st = fv_emit_copy_embedded(dir, path, err);
  }
  if (!st && e->o->frame) st = fv_emit_copy_embedded(dir, "runtime/platform/frame_window.c", err);
  if (!st && e->o->frame) st = fv_emit_copy_embedded(dir, "runtime/platform/frame_window.h", err);
  return st;
}

/* Section `section` of template codegen/templates/<name> (embedded): the lines
 * after its "@@ section" line, up to the next "@@ " line or the end. */
static const char *template_section(const char *name, const char *section, size_t *len) {
  char path[160];
  snprintf(path, sizeof path, "codegen/templates/%s", name);
  const fv_embedded_file *f = fv_embedded_find(path);
  if (!f) return NULL;
  const char *p = f->data, *end = f->data + f->size, *start = NULL;
  const size_t sl = strlen(section);
  while (p < end) {
    const char *eol = memchr(p, '\n', (size_t)(end - p)), *next = eol ? eol + 1 : end;
    if (!strncmp(p, "@@ ", 3)) {
      if (start) break;
      if ((size_t)(next - p) == sl + 4 && !strncmp(p + 3, section, sl)) start = next;
    }
    p = next;
  }
  if (!start) return NULL;
  *len = (size_t)(p - start);
  return start;
}

/* The length of the key of a placeholder @KEY@ (capitals, digits, '_') at p, or 0. */
static size_t placeholder_key(const char *p, const char *end) {
  size_t n = 1;
  while (p + n < end && ((p[n] >= 'A' && p[n] <= 'Z') || (p[n] >= '0' && p[n] <= '9') || p[n] == '_')) n++;
  return n > 1 && p + n < end && p[n] == '@' ? n - 1 : 0;
}

fv_status fv_emit_template(FILE *f, const char *name, const char *section, const fv_template_var *vars, fv_error *err) {
  size_t len;
  const char *p = template_section(name, section, &len);
  if (!p) return fv_fail(err, FV_ERR_FORMAT, "codegen/templates/%s: no section \"%s\" in this fovea binary", name, section);
  const char *end = p + len;
  while (p < end) {
    const size_t key = *p == '@' ? placeholder_key(p, end) : 0;
    if (!key) {
      fputc(*p++, f);
      continue;
    }
    const fv_template_var *v = vars;
    while (v && v->key && (strlen(v->key) != key || strncmp(v->key, p + 1, key))) v++;
    if (!v || !v->key)
      return fv_fail(err, FV_ERR_FORMAT, "codegen/templates/%s: section \"%s\": unknown placeholder @%.*s@", name, section,
                     (int)key, p + 1);
    fputs(v->value, f);
    p += key + 2;
  }
  return FV_OK;
}

fv_status fv_emit_template_file(const char *dir, const char *file, const char *name, const fv_template_var *vars,
                                fv_error *err) {
  char *text = NULL;
  size_t size = 0;
  FILE *f = open_memstream(&text, &size);
  if (!f) return fv_fail(err, FV_ERR_NOMEM, "%s/%s: out of memory", dir, file);
  fv_status st = fv_emit_template(f, name, file, vars, err);
  if (fclose(f) && !st) st = fv_fail(err, FV_ERR_NOMEM, "%s/%s: out of memory", dir, file);
  if (!st) st = fv_emit_write_text(dir, file, text, size, err);
  free(text);
  return st;
}
