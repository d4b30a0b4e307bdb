/* One status type for the whole host library; the message names the file,
 * node or layer and the problem.  Library code never prints or exits. */
#ifndef FOVEA_STATUS_H
#define FOVEA_STATUS_H

typedef enum fv_status {
  FV_OK = 0,
  FV_ERR_IO,          /* cannot open, read or write a file */
  FV_ERR_FORMAT,      /* file exists but is malformed or truncated */
  FV_ERR_UNSUPPORTED, /* valid input that Fovea does not handle */
  FV_ERR_SHAPE,       /* shapes that do not fit together */
  FV_ERR_NOMEM,
  FV_ERR_ARG          /* bad argument from the caller */
} fv_status;

typedef struct fv_error {
  fv_status status;
  char msg[512];
} fv_error;

/* Formats msg into err (if non-null) and returns st, so callers write
 * `return fv_fail(err, FV_ERR_IO, "%s: cannot open", path);` */
fv_status fv_fail(fv_error *err, fv_status st, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

#endif
