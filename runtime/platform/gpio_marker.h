/* A GPIO marker line: high while a frame's inference runs, low otherwise, so
 * a logic analyser (or the emulated board's watcher) sees each frame.
 *
 * The interface hides libgpiod: today it is 1.6 (Debian 12, the v1 character
 * device uAPI behind it); for 2.x only gpio_marker.c changes — chip lookup by
 * scanning /dev/gpiochip*, gpiod_chip_get_line_offset_from_name, one
 * gpiod_line_request for `offset`, gpiod_line_request_set_value — which is why
 * the handles below are opaque and the offset is kept. */
#ifndef FV_GPIO_MARKER_H
#define FV_GPIO_MARKER_H

#include "fovea/status.h"

typedef struct fv_marker {
  void *chip;          /* struct gpiod_chip * (1.x and 2.x) */
  void *line;          /* 1.x: struct gpiod_line *; 2.x: struct gpiod_line_request * */
  unsigned offset;
  int value;
  char what[128];      /* "gpiochip1 [simbank0] line 3 'fovea-marker'", for messages */
} fv_marker;

/* A marker that does nothing (no --gpio). */
void fv_marker_none(fv_marker *m);

/* spec "CHIP:LINE": CHIP a name (gpiochip1), path, label or number; LINE an
 * offset or a line name.  Requests the line as an output driven low.
 * A missing chip or line, or a line already in use, fails with a message that
 * names it (and the consumer holding it). */
fv_status fv_marker_open(fv_marker *m, const char *spec, const char *consumer, fv_error *err);

fv_status fv_marker_set(fv_marker *m, int value, fv_error *err);

/* Drives the line low and releases it; safe on a none or failed marker. */
void fv_marker_close(fv_marker *m);

#endif
