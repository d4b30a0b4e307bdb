#include <stdarg.h>
#include <stdio.h>

#include "plat_error.h"

fv_status fv_plat_fail(fv_error *err, fv_status st, const char *fmt, ...) {
  if (err) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err->msg, sizeof err->msg, fmt, ap);
    va_end(ap);
    err->status = st;
  }
  return st;
}
