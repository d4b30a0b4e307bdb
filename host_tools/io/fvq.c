#include <errno.h>
#include <float.h>
#include <limits.h>
#include <math.h>
#include <openssl/evp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fvq.h"
#include "atomic_file.h"

fv_status fv_file_sha256(const char *path, char hex[65], fv_error *err) {
  FILE *f = fopen(path, "rb");
  if (!f) return fv_fail(err, FV_ERR_IO, "%s: cannot open: %s", path, strerror(errno));
  EVP_MD_CTX *ctx = EVP_MD_CTX_new();
  int ok = ctx && EVP_DigestInit_ex(ctx, EVP_sha256(), NULL);
  unsigned char buf[1 << 16], md[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  size_t got;
  while (ok && (got = fread(buf, 1, sizeof buf, f)) > 0) ok = EVP_DigestUpdate(ctx, buf, got);
  ok = ok && !ferror(f) && EVP_DigestFinal_ex(ctx, md, &len) && len == 32;
  EVP_MD_CTX_free(ctx);
  fclose(f);
  if (!ok) return fv_fail(err, FV_ERR_IO, "%s: cannot read to hash it", path);
  for (int i = 0; i < 32; i++) sprintf(hex + 2 * i, "%02x", md[i]);
  return FV_OK;
}

/* A whole number in [lo, hi], or -1 when it is none: atoi is undefined
 * behaviour out of int's range. */
static long whole(const char *s, long lo, long hi) {
  char *e;
  errno = 0;
  long v = strtol(s, &e, 10);
  return e == s || *e || errno || v < lo || v > hi ? -1 : v;
}

static const char *storage_name(fv_storage s) { return s == FV_STORE_S8 ? "s8" : s == FV_STORE_F16 ? "f16" : "f32"; }

static int has_space(const char *s) {
  for (; *s; s++)
    if (*s == ' ' || *s == '\t' || *s == '\n' || *s == '\r') return 1;
  return 0;
}

fv_status fv_fvq_write(const char *path, const fv_graph *g, const fv_fvq_info *info,
                       const double *f16_absmax, fv_error *err) {
  char hex[65];
  fv_status st = fv_file_sha256(g->path, hex, err);
  if (st) return st;
  fv_atomic_file af;
  if ((st = fv_atomic_open(&af, path, err))) return st;
  const char *base = strrchr(g->path, '/');
  fprintf(af.fp, "fovea-qparams 1\nmodel %s\nsha256 %s\nmethod %s\nframes %d\nprecision %s\n",
          base ? base + 1 : g->path, hex, info->method, info->frames, info->mixed ? "mixed" : "int8");
  for (int t = 0; t < g->num_tensors; t++) {
    const fv_tensor *ts = &g->tensors[t];
    if (!ts->q.has_range) continue;
    if (has_space(ts->name)) {
      fv_atomic_abort(&af);
      return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: tensor \"%s\": names with spaces cannot be recorded", path, ts->name);
    }
    fprintf(af.fp, "range %s %.9g %.9g\n", ts->name, ts->q.lo, ts->q.hi);
  }
  for (int n = 0; info->mixed && n < g->num_nodes; n++)
    if (!g->nodes[n].dead) fprintf(af.fp, "node %s %s\n", g->nodes[n].name, storage_name(g->nodes[n].precision));
  for (int t = 0; f16_absmax && t < g->num_tensors; t++)
    if (f16_absmax[t] > 65504.0) fprintf(af.fp, "f16-overflow %s %.6g\n", g->tensors[t].name, f16_absmax[t]);
  fprintf(af.fp, "end\n");
  return fv_atomic_commit(&af, err);
}

static int find_node(const fv_graph *g, const char *name) {
  for (int n = 0; n < g->num_nodes; n++)
    if (!g->nodes[n].dead && !strcmp(g->nodes[n].name, name)) return n;
  return -1;
}

fv_status fv_fvq_read(const char *path, fv_graph *g, fv_fvq_info *info, fv_storage *choice, fv_error *err) {
  FILE *f = fopen(path, "r");
  if (!f) return fv_fail(err, FV_ERR_IO, "%s: cannot open: %s", path, strerror(errno));
  char line[2048], hex[65];
  fv_status st = fv_file_sha256(g->path, hex, err);
  int lineno = 0, ended = 0, version = 0, have_sha = 0;
  memset(info, 0, sizeof *info);
  while (!st && !ended && fgets(line, sizeof line, f)) {
    lineno++;
    if (!strchr(line, '\n') && !feof(f)) {
      st = fv_fail(err, FV_ERR_FORMAT, "%s:%d: line too long", path, lineno);
      break;
    }
    char key[64], a[1024], b[64], c[64], extra[8];
    int nf = sscanf(line, "%63s %1023s %63s %63s %7s", key, a, b, c, extra);
    if (nf <= 0 || key[0] == '#') continue;
    if (lineno == 1) {
      if (strcmp(key, "fovea-qparams") || nf != 2 || (version = (int)whole(a, 0, INT_MAX)) != 1)
        st = fv_fail(err, FV_ERR_FORMAT, "%s: not a Fovea quantization file (version 1)", path);
    } else if (!strcmp(key, "sha256") && nf == 2) {
      have_sha = 1;
      if (strcmp(a, hex))
        st = fv_fail(err, FV_ERR_ARG, "%s: made for another model (its sha256 differs from %s's)", path, g->path);
    } else if (!strcmp(key, "model") && nf == 2) {
    } else if (!strcmp(key, "method") && nf == 2) {
      snprintf(info->method, sizeof info->method, "%.31s", a);
    } else if (!strcmp(key, "frames") && nf == 2) {
      if ((info->frames = (int)whole(a, 0, INT_MAX)) < 0)
        st = fv_fail(err, FV_ERR_FORMAT, "%s:%d: frames \"%.32s\": not a count", path, lineno, a);
    } else if (!strcmp(key, "precision") && nf == 2 && (!strcmp(a, "int8") || !strcmp(a, "mixed"))) {
      info->mixed = !strcmp(a, "mixed");
    } else if (!strcmp(key, "range") && nf == 4) {
      int t = fv_graph_find_tensor(g, a);
      char *e1, *e2;
      double lo = strtod(b, &e1), hi = strtod(c, &e2);
      if (t < 0) st = fv_fail(err, FV_ERR_FORMAT, "%s:%d: no tensor \"%s\" in %s", path, lineno, a, g->path);
      /* stored as float: beyond FLT_MAX the conversion is undefined (C11 6.3.1.5) */
      else if (*e1 || *e2 || !(fabs(lo) <= FLT_MAX) || !(fabs(hi) <= FLT_MAX) || lo > hi)
        st = fv_fail(err, FV_ERR_FORMAT, "%s:%d: bad range for \"%s\"", path, lineno, a);
      else g->tensors[t].q.has_range = 1, g->tensors[t].q.lo = (float)lo, g->tensors[t].q.hi = (float)hi;
    } else if (!strcmp(key, "node") && nf == 3) {
      int n = find_node(g, a);
      fv_storage s = !strcmp(b, "s8") ? FV_STORE_S8 : !strcmp(b, "f16") ? FV_STORE_F16 : FV_STORE_F32;
      if (n < 0) st = fv_fail(err, FV_ERR_FORMAT, "%s:%d: no node \"%s\" in %s", path, lineno, a, g->path);
      else if (strcmp(b, "s8") && strcmp(b, "f16") && strcmp(b, "f32"))
        st = fv_fail(err, FV_ERR_FORMAT, "%s:%d: precision \"%s\" (s8, f16, f32)", path, lineno, b);
      else if (choice) choice[n] = s;
    } else if (!strcmp(key, "f16-overflow") && nf == 3) {
    } else if (!strcmp(key, "end") && nf == 1) {
      ended = 1;
    } else {
      st = fv_fail(err, FV_ERR_FORMAT, "%s:%d: unknown line \"%s\"", path, lineno, key);
    }
  }
  if (!st && ferror(f)) st = fv_fail(err, FV_ERR_IO, "%s: read failed: %s", path, strerror(errno));  /* a directory: EISDIR */
  if (!st && !version) st = fv_fail(err, FV_ERR_FORMAT, "%s: empty file", path);
  if (!st && !ended) st = fv_fail(err, FV_ERR_FORMAT, "%s: truncated (no \"end\" line)", path);
  /* the hash is what ties ranges to one model: rdae8 and rdae16 share every tensor name */
  if (!st && !have_sha) st = fv_fail(err, FV_ERR_FORMAT, "%s: no sha256 line: cannot tell which model it was made for", path);
  fclose(f);
  return st;
}
