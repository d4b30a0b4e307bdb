/* Error reporting for the target-side platform layer.  It uses the project's
 * fv_status/fv_error types but not the host library's fv_fail, so the board
 * binary links without libfovea_host.  Like the host library, nothing here
 * prints or exits: the runner decides. */
#ifndef FV_PLAT_ERROR_H
#define FV_PLAT_ERROR_H

#include "fovea/status.h"

/* Formats msg into err (if non-null) and returns st. */
fv_status fv_plat_fail(fv_error *err, fv_status st, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

#endif
