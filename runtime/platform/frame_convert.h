/* Camera frames (YUYV, UYVY, NV12, RGB24 as V4L2 lays them out) into a model's
 * float32 NCHW input tensor.  Pure C, no allocation, no libm: every target
 * gives bit-identical tensors for the same bytes (with -ffp-contract=off), so
 * a host run on captured frames reproduces a board run exactly.
 * The colour maths is written out in docs/target.md. */
#ifndef FV_FRAME_CONVERT_H
#define FV_FRAME_CONVERT_H

#include <stddef.h>
#include <stdint.h>

#include "fovea/status.h"

#define FV_FRAME_MAX_DIM 16384  /* bounds width/height so size maths cannot overflow */

typedef enum fv_pixfmt {
  FV_PIX_YUYV,   /* packed 4:2:2, Y0 Cb Y1 Cr */
  FV_PIX_UYVY,   /* packed 4:2:2, Cb Y0 Cr Y1 */
  FV_PIX_NV12,   /* Y plane, then interleaved CbCr at half resolution */
  FV_PIX_RGB24,  /* packed R G B, 8 bits each */
  FV_PIX_COUNT
} fv_pixfmt;

typedef enum fv_ycbcr_matrix { FV_MATRIX_BT601, FV_MATRIX_BT709 } fv_ycbcr_matrix;
typedef enum fv_ycbcr_range { FV_RANGE_LIMITED, FV_RANGE_FULL } fv_ycbcr_range;

typedef struct fv_frame_desc {
  fv_pixfmt format;
  int width, height;
  size_t stride;            /* bytes per row (NV12: of both planes, as V4L2's bytesperline) */
  fv_ycbcr_matrix matrix;   /* YUV formats only */
  fv_ycbcr_range range;     /* YUV formats only; RGB24 is always full range */
} fv_frame_desc;

const char *fv_pixfmt_name(fv_pixfmt f);          /* "YUYV", ...; "?" if out of range */
int fv_pixfmt_parse(const char *name, fv_pixfmt *out);  /* 0 on success, -1 unknown */
uint32_t fv_pixfmt_fourcc(fv_pixfmt f);           /* the V4L2 fourcc */
int fv_pixfmt_from_fourcc(uint32_t fourcc, fv_pixfmt *out);

/* Smallest stride and byte count a frame of this format and size needs. */
size_t fv_frame_min_stride(fv_pixfmt f, int width);
size_t fv_frame_min_bytes(const fv_frame_desc *d);

/* Checks dims, format and stride; the message says what is wrong. */
fv_status fv_frame_check(const fv_frame_desc *d, fv_error *err);

/* Converts one frame of `bytes` bytes into dst, a 1 x channels x out_h x out_w
 * float tensor.  channels 3: R, G, B planes in [0,1]; channels 1: luma Y' in
 * [0,1].  A frame of another size is resampled by nearest neighbour (pixel
 * centres, integer maths).  Values outside the nominal range (limited-range
 * footroom/headroom, out-of-gamut YCbCr) are clamped to [0,1]. */
fv_status fv_frame_to_nchw(const fv_frame_desc *d, const uint8_t *data, size_t bytes,
                           float *dst, int channels, int out_h, int out_w, fv_error *err);

#endif
