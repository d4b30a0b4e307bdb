/* A tiny .npy reader and writer for the target: float32 and uint8 only, no
 * heap, plain read/write syscalls (stdio would allocate its buffer).  The host
 * library's fv_npy_read (host_tools/io) converts more dtypes into a heap
 * fv_array; this one fills caller memory so the frame loop never allocates. */
#ifndef FV_NPY_FRAME_H
#define FV_NPY_FRAME_H

#include <stddef.h>
#include <stdint.h>

#include "fovea/status.h"

#define FV_NPY_MAX_RANK 4

typedef enum fv_npy_dtype { FV_NPY_F32, FV_NPY_U8 } fv_npy_dtype;

typedef struct fv_npy_info {
  fv_npy_dtype dtype;
  int rank;
  int64_t dims[FV_NPY_MAX_RANK];
  size_t bytes;      /* payload size: product of dims times the item size */
} fv_npy_info;

/* Reads only the header (for sizing buffers at start-up). */
fv_status fv_npy_probe(const char *path, fv_npy_info *info, fv_error *err);

/* Reads a C-order little-endian .npy of dtype <f4 or |u1, rank 1..4, into buf.
 * A payload larger than cap, or shorter than the header claims: an error. */
fv_status fv_npy_load(const char *path, void *buf, size_t cap, fv_npy_info *info, fv_error *err);

/* Writes data (C order, native little-endian) with the given shape. */
fv_status fv_npy_save(const char *path, fv_npy_dtype dtype, const int64_t *dims, int rank, const void *data,
                      fv_error *err);

#endif
