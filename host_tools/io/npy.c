#include <errno.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "atomic_file.h"
#include "npy.h"

/* .npy layout: "\x93NUMPY", major, minor, header length (u16 in 1.0, u32 in
 * 2.0/3.0), then a Python dict literal such as
 *   {'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }
 * and the raw data. */

enum { T_F2, T_F4, T_F8, T_I4, T_I8 };

static const struct {
  const char *descr;
  int type, size;
} dtypes[] = {
    {"<f2", T_F2, 2}, {"<f4", T_F4, 4}, {"<f8", T_F8, 8}, {"<i4", T_I4, 4}, {"<i8", T_I8, 8},
};

static uint64_t le(const unsigned char *p, int n) {
  uint64_t v = 0;
  for (int i = n - 1; i >= 0; i--) v = v << 8 | p[i];
  return v;
}

static int host_is_little_endian(void) {
  const uint32_t one = 1;
  unsigned char b;
  memcpy(&b, &one, 1);
  return b == 1;
}

static float bits_f32(uint32_t u) {
  float f;
  memcpy(&f, &u, 4);
  return f;
}

/* Exact: every binary16 value, subnormals included, is a float32.  NaN
 * payloads are kept (shifted), as NumPy does. */
static float half_to_float(uint16_t h) {
  uint32_t sign = (uint32_t)(h & 0x8000) << 16;
  uint32_t e = h >> 10 & 0x1f, m = h & 0x3ff;
  if (e == 0x1f) return bits_f32(sign | 0x7f800000 | m << 13);
  if (e != 0) return bits_f32(sign | (e + 112) << 23 | m << 13);
  if (m == 0) return bits_f32(sign);
  /* subnormal: normalise the mantissa */
  e = 113;
  while (!(m & 0x400)) m <<= 1, e--;
  return bits_f32(sign | e << 23 | (m & 0x3ff) << 13);
}

static float convert(const unsigned char *p, int type) {
  uint64_t u;
  double d;
  switch (type) {
  case T_F2: return half_to_float((uint16_t)le(p, 2));
  case T_F4: return bits_f32((uint32_t)le(p, 4));
  case T_F8: u = le(p, 8); memcpy(&d, &u, 8); return (float)d;
  case T_I4: return (float)(int32_t)(uint32_t)le(p, 4);
  default: return (float)(int64_t)le(p, 8);
  }
}

/* --- the header dict -------------------------------------------------------- */

typedef struct {
  const char *s, *end;
} cursor;

static void skip_ws(cursor *c) {
  while (c->s < c->end && (*c->s == ' ' || *c->s == '\t' || *c->s == '\n' || *c->s == '\r'))
    c->s++;
}

static int eat(cursor *c, char ch) {
  skip_ws(c);
  if (c->s < c->end && *c->s == ch) return c->s++, 1;
  return 0;
}

/* A quoted string without escapes (none of the keys or dtypes need them);
 * copied into buf, NUL-terminated. */
static int parse_str(cursor *c, char *buf, size_t size) {
  skip_ws(c);
  if (c->s >= c->end || (*c->s != '\'' && *c->s != '"')) return 0;
  char q = *c->s++;
  size_t n = 0;
  while (c->s < c->end && *c->s != q) {
    if (*c->s == '\\' || n + 1 >= size) return 0;
    buf[n++] = *c->s++;
  }
  if (c->s >= c->end) return 0;
  c->s++;
  buf[n] = '\0';
  return 1;
}

static int parse_word(cursor *c, const char *w) {
  size_t n = strlen(w);
  skip_ws(c);
  if ((size_t)(c->end - c->s) < n || memcmp(c->s, w, n) != 0) return 0;
  c->s += n;
  return 1;
}

/* (d0, d1, ...) with a trailing comma allowed; Python ints may carry an L
 * suffix in files written by Python 2. */
static int parse_shape(cursor *c, fv_array *a, int *too_many) {
  if (!eat(c, '(')) return 0;
  a->rank = 0;
  for (;;) {
    if (eat(c, ')')) return 1;
    skip_ws(c);
    if (c->s >= c->end || *c->s < '0' || *c->s > '9') return 0;
    int64_t v = 0;
    while (c->s < c->end && *c->s >= '0' && *c->s <= '9') {
      if (v > (INT64_MAX - 9) / 10) return 0;
      v = v * 10 + (*c->s++ - '0');
    }
    if (c->s < c->end && (*c->s == 'L' || *c->s == 'l')) c->s++;
    if (a->rank == FV_MAX_RANK) return *too_many = 1, 0;
    a->dims[a->rank++] = v;
    if (!eat(c, ',')) return eat(c, ')');
  }
}

fv_status fv_npy_read(const char *path, fv_array *out, fv_error *err) {
  fv_status st = FV_OK;
  char *hdr = NULL;
  unsigned char *buf = NULL;
  memset(out, 0, sizeof *out);

  FILE *fp = fopen(path, "rb");
  if (!fp) return fv_fail(err, FV_ERR_IO, "%s: cannot open: %s", path, strerror(errno));
  struct stat sb;
  if (fstat(fileno(fp), &sb) != 0 || !S_ISREG(sb.st_mode)) {
    st = fv_fail(err, FV_ERR_IO, "%s: not a regular file", path);
    goto done;
  }
  uint64_t fsize = (uint64_t)sb.st_size;

  unsigned char pre[12];
  if (fsize < 10 || fread(pre, 1, 10, fp) != 10 || memcmp(pre, "\x93NUMPY", 6) != 0) {
    st = fv_fail(err, FV_ERR_FORMAT, "%s: not a .npy file", path);
    goto done;
  }
  int major = pre[6], minor = pre[7];
  uint64_t hlen, hstart;
  if (major == 1 && minor == 0) {
    hlen = le(pre + 8, 2);
    hstart = 10;
  } else if ((major == 2 || major == 3) && minor == 0) {
    if (fsize < 12 || fread(pre + 10, 1, 2, fp) != 2) {
      st = fv_fail(err, FV_ERR_FORMAT, "%s: truncated header", path);
      goto done;
    }
    hlen = le(pre + 8, 4);
    hstart = 12;
  } else {
    st = fv_fail(err, FV_ERR_FORMAT, "%s: unsupported .npy version %d.%d", path, major, minor);
    goto done;
  }
  if (hlen > fsize - hstart) {
    st = fv_fail(err, FV_ERR_FORMAT, "%s: header length %llu runs past the end of the file",
                 path, (unsigned long long)hlen);
    goto done;
  }
  hdr = malloc(hlen + 1);
  if (!hdr) {
    st = fv_fail(err, FV_ERR_NOMEM, "%s: out of memory for the header", path);
    goto done;
  }
  if (fread(hdr, 1, hlen, fp) != hlen) {
    st = fv_fail(err, FV_ERR_IO, "%s: read failed", path);
    goto done;
  }
  hdr[hlen] = '\0';

  /* Keys may come in any order; each must appear exactly once. */
  char descr[16] = "";
  int fortran = -1, have_shape = 0, too_many = 0;
  cursor c = {hdr, hdr + hlen};
  if (!eat(&c, '{')) goto bad_header;
  while (!eat(&c, '}')) {
    char key[32];
    if (!parse_str(&c, key, sizeof key) || !eat(&c, ':')) goto bad_header;
    if (!strcmp(key, "descr") && !descr[0]) {
      if (!parse_str(&c, descr, sizeof descr) || !descr[0]) {
        st = fv_fail(err, FV_ERR_FORMAT, "%s: unsupported dtype (structured or malformed)",
                     path);
        goto done;
      }
    } else if (!strcmp(key, "fortran_order") && fortran < 0) {
      if (parse_word(&c, "True")) fortran = 1;
      else if (parse_word(&c, "False")) fortran = 0;
      else goto bad_header;
    } else if (!strcmp(key, "shape") && !have_shape) {
      if (!parse_shape(&c, out, &too_many)) {
        if (too_many) {
          st = fv_fail(err, FV_ERR_UNSUPPORTED, "%s: more than %d dimensions", path,
                       FV_MAX_RANK);
          goto done;
        }
        goto bad_header;
      }
      have_shape = 1;
    } else {
      goto bad_header;
    }
    if (!eat(&c, ',')) {
      if (!eat(&c, '}')) goto bad_header;
      break;
    }
  }
  if (!descr[0] || fortran < 0 || !have_shape) goto bad_header;
  skip_ws(&c);
  if (c.s != c.end) goto bad_header;

  if (fortran) {
    st = fv_fail(err, FV_ERR_FORMAT, "%s: Fortran-order arrays are not supported", path);
    goto done;
  }
  int type = -1, isize = 0;
  for (size_t i = 0; i < sizeof dtypes / sizeof dtypes[0]; i++)
    if (!strcmp(descr, dtypes[i].descr)) type = dtypes[i].type, isize = dtypes[i].size;
  if (type < 0) {
    st = fv_fail(err, FV_ERR_FORMAT, "%s: unsupported dtype '%s'%s (need <f2, <f4, <f8, <i4 "
                 "or <i8)", path, descr, descr[0] == '>' ? " (big-endian)" : "");
    goto done;
  }

  /* Shape product and byte count, both checked against overflow and against
   * what the file holds, before anything is allocated. */
  uint64_t count = 1, avail = fsize - hstart - hlen;
  for (int i = 0; i < out->rank; i++) {
    uint64_t d = (uint64_t)out->dims[i];
    if (d != 0 && count > UINT64_MAX / d) {
      st = fv_fail(err, FV_ERR_FORMAT, "%s: shape is too large", path);
      goto done;
    }
    count *= d;
  }
  if (count > avail / (uint64_t)isize || count > SIZE_MAX / sizeof(float)) {
    st = fv_fail(err, FV_ERR_FORMAT, "%s: shape needs %llu elements but the file holds %llu",
                 path, (unsigned long long)count, (unsigned long long)(avail / (uint64_t)isize));
    goto done;
  }

  out->data = malloc(count ? (size_t)count * sizeof(float) : 1);
  buf = malloc(4096 * 8);
  if (!out->data || !buf) {
    st = fv_fail(err, FV_ERR_NOMEM, "%s: out of memory for %llu elements", path,
                 (unsigned long long)count);
    goto done;
  }
  if (type == T_F4 && host_is_little_endian()) {  /* the file's bytes are the floats: read them in place */
    if (fread(out->data, sizeof(float), (size_t)count, fp) != (size_t)count)
      st = fv_fail(err, FV_ERR_FORMAT, "%s: data is truncated", path);
    goto done;
  }
  for (uint64_t i = 0; i < count;) {
    size_t n = count - i < 4096 ? (size_t)(count - i) : 4096;
    if (fread(buf, (size_t)isize, n, fp) != n) {
      st = fv_fail(err, FV_ERR_FORMAT, "%s: data is truncated", path);
      goto done;
    }
    for (size_t k = 0; k < n; k++) out->data[i + k] = convert(buf + k * (size_t)isize, type);
    i += n;
  }
  goto done;

bad_header:
  st = fv_fail(err, FV_ERR_FORMAT, "%s: malformed header", path);
done:
  if (st != FV_OK) fv_array_free(out);
  free(hdr);
  free(buf);
  fclose(fp);
  return st;
}

fv_status fv_npy_write(const char *path, const fv_array *a, fv_error *err) {
  if (a->rank < 0 || a->rank > FV_MAX_RANK)
    return fv_fail(err, FV_ERR_ARG, "%s: rank %d out of range", path, a->rank);
  char hdr[512];
  int n = snprintf(hdr, sizeof hdr, "{'descr': '<f4', 'fortran_order': False, 'shape': (");
  uint64_t count = 1;
  for (int i = 0; i < a->rank; i++) {
    if (a->dims[i] < 0) return fv_fail(err, FV_ERR_ARG, "%s: negative dimension", path);
    uint64_t d = (uint64_t)a->dims[i];
    if (d != 0 && count > SIZE_MAX / sizeof(float) / d)
      return fv_fail(err, FV_ERR_ARG, "%s: shape is too large", path);
    count *= d;
    n += snprintf(hdr + n, sizeof hdr - (size_t)n, "%lld%s", (long long)a->dims[i],
                  i + 1 < a->rank ? ", " : a->rank == 1 ? "," : "");
  }
  n += snprintf(hdr + n, sizeof hdr - (size_t)n, "), }");
  if (count && !a->data) return fv_fail(err, FV_ERR_ARG, "%s: array has no data", path);
  /* Pad with spaces so the data starts 64-byte aligned, as NumPy does. */
  int total = (10 + n + 1 + 63) / 64 * 64;
  while (10 + n + 1 < total) hdr[n++] = ' ';
  hdr[n++] = '\n';

  fv_atomic_file f;
  fv_status st = fv_atomic_open(&f, path, err);
  if (st != FV_OK) return st;
  unsigned char pre[10] = {0x93, 'N', 'U', 'M', 'P', 'Y', 1, 0,
                           (unsigned char)(n & 0xff), (unsigned char)(n >> 8)};
  if ((st = fv_atomic_write(&f, pre, sizeof pre, err)) != FV_OK ||
      (st = fv_atomic_write(&f, hdr, (size_t)n, err)) != FV_OK)
    return st;
  if (host_is_little_endian()) {  /* '<f4' is the floats' own bytes */
    if (count && (st = fv_atomic_write(&f, a->data, (size_t)count * sizeof(float), err)) != FV_OK) return st;
    return fv_atomic_commit(&f, err);
  }
  unsigned char buf[4096 * 4];
  for (size_t i = 0; i < count;) {
    size_t k = count - i < 4096 ? count - i : 4096;
    for (size_t j = 0; j < k; j++) {
      uint32_t u;
      memcpy(&u, &a->data[i + j], 4);
      for (int b = 0; b < 4; b++) buf[j * 4 + (size_t)b] = (unsigned char)(u >> (8 * b));
    }
    if ((st = fv_atomic_write(&f, buf, 4 * k, err)) != FV_OK) return st;
    i += k;
  }
  return fv_atomic_commit(&f, err);
}
