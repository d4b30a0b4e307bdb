/* .fvq: a model's quantization parameters as a versioned text file, tied to
 * the exact ONNX file by its SHA-256.
 *
 *   fovea-qparams 1
 *   model rdae16.onnx
 *   sha256 <64 hex digits>
 *   method percentile
 *   frames 24
 *   precision int8 | mixed
 *   range <tensor> <lo> <hi>          one per calibrated tensor
 *   node <node> s8 | f16 | f32        mixed precision: the choice per core node
 *   f16-overflow <tensor> <absmax>    tensors whose float range exceeds 65504
 *   end
 */
#ifndef FV_QUANT_FVQ_H
#define FV_QUANT_FVQ_H

#include "../../codegen/ir.h"

typedef struct fv_fvq_info {
  char method[32];
  int frames;
  int mixed;                 /* node precisions recorded */
} fv_fvq_info;

/* Hex SHA-256 of a file. */
fv_status fv_file_sha256(const char *path, char hex[65], fv_error *err);

/* Writes g's ranges (and, for mixed, node precisions) atomically. */
fv_status fv_fvq_write(const char *path, const fv_graph *g, const fv_fvq_info *info,
                       const double *f16_absmax, fv_error *err);

/* Applies a .fvq to a prepared graph: checks the model hash, sets ranges;
 * for a mixed file fills choice[node] (g->num_nodes entries, may be NULL). */
fv_status fv_fvq_read(const char *path, fv_graph *g, fv_fvq_info *info, fv_storage *choice, fv_error *err);

#endif
