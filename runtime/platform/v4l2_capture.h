/* V4L2 capture for the target runner: open a single-planar capture device,
 * negotiate pixel format and size, stream through a small ring of mmap'd
 * buffers, and wait for frames with a timeout.  No heap: the ring lives in
 * the fv_v4l2 struct, the frames in the driver's buffers.
 *
 * Every failure says why in fv_error and classifies itself in `fault`, so the
 * caller can tell a frame to skip from a stream to restart from a device that
 * is gone.  fv_v4l2_close() always returns the struct to the closed state, so
 * close + open is a clean reopen (policy: docs/target.md). */
#ifndef FV_V4L2_CAPTURE_H
#define FV_V4L2_CAPTURE_H

#include <stddef.h>
#include <stdint.h>

#include "fovea/status.h"
#include "frame_convert.h"

#define FV_V4L2_MAX_BUFFERS 8

typedef enum fv_v4l2_fault {
  FV_V4L2_NONE,
  FV_V4L2_MISSING,   /* no such node, or not a single-planar streaming capture device */
  FV_V4L2_REFUSED,   /* pixel format, size or buffers refused (or device busy) */
  FV_V4L2_TIMEOUT,   /* no frame within the timeout */
  FV_V4L2_GONE,      /* the device disconnected (ENODEV) */
  FV_V4L2_STREAM,    /* streaming failed (EIO, queue error): close and reopen */
  FV_V4L2_BADFRAME,  /* one frame flagged corrupt or short: skipped, stream goes on */
  FV_V4L2_INTR       /* a signal interrupted the wait */
} fv_v4l2_fault;

const char *fv_v4l2_fault_name(fv_v4l2_fault f);

typedef struct fv_v4l2_config {
  fv_pixfmt format;
  int width, height;   /* asked for; the driver may adjust (see fv_v4l2.adjusted) */
  unsigned buffers;    /* ring size asked for, 2..FV_V4L2_MAX_BUFFERS */
  int matrix;          /* -1: from the driver's colorimetry, else an fv_ycbcr_matrix */
  int range;           /* -1: from the driver's colorimetry, else an fv_ycbcr_range */
} fv_v4l2_config;

typedef struct fv_v4l2_frame {
  const uint8_t *data;   /* valid until fv_v4l2_release or the next fv_v4l2_next */
  size_t bytes;
  uint32_t sequence;     /* driver's frame counter: gaps are dropped frames */
  int64_t timestamp_ns;  /* driver's capture time (CLOCK_MONOTONIC for most drivers) */
} fv_v4l2_frame;

typedef struct fv_v4l2 {
  int fd;                         /* -1 when closed */
  char path[128];
  char driver[17], card[33];
  fv_frame_desc desc;             /* what the driver settled on */
  size_t sizeimage;
  char adjusted[192];             /* "asked 320x240, driver gave 320x180", or "" */
  char offered[128];              /* formats the driver lists, for messages */
  unsigned n_buffers;
  struct {
    void *start;
    size_t length;
  } buf[FV_V4L2_MAX_BUFFERS];
  int streaming;
  int held;                       /* index of the buffer the caller holds, or -1 */
  fv_v4l2_fault fault;            /* why the last call failed */
} fv_v4l2;

/* Puts c in the closed state (so fv_v4l2_close is always safe). */
void fv_v4l2_init(fv_v4l2 *c);

/* Opens path, negotiates cfg, maps the buffers, queues them and starts streaming. */
fv_status fv_v4l2_open(fv_v4l2 *c, const char *path, const fv_v4l2_config *cfg, fv_error *err);

/* Waits up to timeout_ms for the next frame and hands it out until
 * fv_v4l2_release (a held buffer is requeued first). */
fv_status fv_v4l2_next(fv_v4l2 *c, int timeout_ms, fv_v4l2_frame *f, fv_error *err);

/* Gives the held buffer back to the driver. */
fv_status fv_v4l2_release(fv_v4l2 *c, fv_error *err);

/* Stops streaming, unmaps, frees the driver's buffers and closes; tolerates a
 * half-open or disconnected device. */
void fv_v4l2_close(fv_v4l2 *c);

#endif
