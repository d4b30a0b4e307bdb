/* The target-side sources, embedded in the host binary at build time
 * (scripts/embed_sources.py), for the code generator to copy out. */
#ifndef FV_CODEGEN_EMBEDDED_H
#define FV_CODEGEN_EMBEDDED_H

#include <stddef.h>

typedef struct fv_embedded_file {
  const char *path;   /* as in the repository: "runtime/kernels/conv2d_s8_ref.c" */
  size_t size;
  const char *data;
} fv_embedded_file;

extern const fv_embedded_file fv_embedded_files[];
extern const size_t fv_embedded_count;

const fv_embedded_file *fv_embedded_find(const char *path);

#endif
