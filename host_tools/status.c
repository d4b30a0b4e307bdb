#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

#include "fovea/array.h"
#include "fovea/status.h"

fv_status fv_fail(fv_error *err, fv_status st, const char *fmt, ...) {
  if (err) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err->msg, sizeof err->msg, fmt, ap);
    va_end(ap);
    err->status = st;
  }
  return st;
}

size_t fv_array_count(const fv_array *a) {
  size_t n = 1;
  for (int i = 0; i < a->rank; i++) n *= (size_t)a->dims[i];
  return n;
}

void fv_array_free(fv_array *a) {
  free(a->data);
  a->data = NULL;
  a->rank = 0;
}
