/* The emitter's own declarations, shared by its files: emit.c drives (and
 * picks the board's kernel variants), emit_names.c names tensors and writes
 * expressions, emit_weights.c writes weights.c, emit_layers.c and
 * emit_bands.c write model.c's layer calls (layer by layer; fused chains),
 * emit_model.c writes the rest of model.c and model.h, emit_files.c writes
 * files, fills the templates and copies the runtime sources. */
#ifndef FV_CODEGEN_EMIT_INTERNAL_H
#define FV_CODEGEN_EMIT_INTERNAL_H

#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "../runtime/kernels/conv2d_s8.h"
#include "../runtime/kernels/ukernels.h"
#include "fovea/fp16.h"
#include "../runtime/platform/frame_window.h"
#include "ir.h"
#include "lower_s8.h"
#include "node_params.h"
#include "tiling.h"
#include "planner.h"
#include "shape.h"

typedef struct emitter {
  const fv_graph *g;
  const fv_mem_plan *plan;
  const struct fv_emit_opts *o;  /* emit.h, not included: emit.c includes this header, and a circle is refused */
  FILE *c, *w, *h;             /* model.c, weights.c, weights.h */
  unsigned used;               /* kernel families called (bits of enum family) */
  fv_conv_isa s8_isa;          /* the optimized int8 convolution the board runs */
  fv_conv_isa f32_isa;         /* and the fp32 one (FV_ISA_REF: the reference kernel) */
  const char *uk_isa;          /* the optimized elementwise kernels' variant (ukernels.h) */
  size_t scratch;              /* bytes of kernel scratch after the planned arena */
  fv_conv_isa f16_isa;         /* the fp16 convolution (binary16 storage) the board runs */
  const char *dir;             /* the output directory, for messages */
} emitter;

enum family {
  K_CONV_F32 = 1 << 0, K_CONV_S8 = 1 << 1, K_POOL_F32 = 1 << 2, K_POOL_S8 = 1 << 3, K_RESIZE = 1 << 4,
  K_SHUFFLE = 1 << 5, K_COPY = 1 << 6, K_BINARY_F32 = 1 << 7, K_UNARY_F32 = 1 << 8, K_ELTWISE_S8 = 1 << 9,
  K_QUANTIZE = 1 << 10, K_FP16 = 1 << 11, K_CONV_S8_FAST = 1 << 12, K_CONV_F32_FAST = 1 << 13,
  K_CONV_F16_FAST = 1 << 14,
  K_CONV_VARIANTS = 1 << 15,  /* the int8 repacking and ISA variants every optimized convolution links */
  /* the optimized kernels of runtime/kernels/ukernels.h: <op>_<isa>.c and the portable form each (emit_files.c) */
  K_UK_REQUANT = 1 << 16, K_UK_ADD = 1 << 17, K_UK_QUANT = 1 << 18, K_UK_POOL = 1 << 19, K_UK_RESIZE = 1 << 20,
  K_UK_BINARY = 1 << 21, K_UK_SHUFFLE = 1 << 22,
  K_UK_POOL_ROWS = 1 << 23, K_UK_RESIZE_ROWS = 1 << 24,  /* their row-view forms, called directly in a band */
  K_UK_SANITIZE = 1 << 25,  /* the graph-input clamp, called directly (memory-bound: one thread streams it) */
  K_UK_MAXPOOL = 1 << 26,   /* int8 max pooling of any other window (maxpool_s8.h) */
  K_SOFTMAX = 1 << 27,
  K_KERNEL_APPLY = 1 << 28,  /* kernel_apply.h: its references and int8 twins */
};
#define K_UK_DIRECT (K_UK_SHUFFLE | K_UK_POOL_ROWS | K_UK_RESIZE_ROWS | K_UK_SANITIZE)  /* not through run_uk */
#define K_UK_ANY (K_UK_REQUANT | K_UK_ADD | K_UK_QUANT | K_UK_POOL | K_UK_MAXPOOL | K_UK_RESIZE | K_UK_BINARY | K_UK_DIRECT)

/* The variant suffix of an entry point whose portable form is the reference
 * kernel (ukernels.h): the board's vector ISA, or "ref" where it has none. */
static inline const char *fv_emit_uk_ref_isa(const emitter *e) { return strcmp(e->uk_isa, "scalar") ? e->uk_isa : "ref"; }

/* fp16 tensors are binary16 bit patterns (docs/numerics.md) */
static inline const char *fv_emit_ctype(fv_storage s) { return s == FV_STORE_S8 ? "int8_t" : s == FV_STORE_F16 ? "uint16_t" : "float"; }
static inline int fv_emit_elem_bytes(fv_storage s) { return s == FV_STORE_S8 ? 1 : s == FV_STORE_F16 ? 2 : 4; }
static inline void fv_emit_dims4(const fv_graph *g, int t, int64_t d[4]) { fv_tensor_dims4(&g->tensors[t], d); }

/* emit_names.c */
void fv_emit_off_name(const fv_graph *g, int t, char *out, size_t size);
void fv_emit_buf_expr(const emitter *e, int t, char *out, size_t size);
void fv_emit_operand_expr(const emitter *e, const fv_node *n, int k, char *out, size_t size);
const char *fv_emit_float_lit(float v, char buf[40]);
void fv_emit_print_float(FILE *f, float v);
void fv_emit_shape_text(const fv_graph *g, int t, char *out, size_t size);
void fv_emit_band_off_name(const fv_graph *g, int t, char *out, size_t size);
const char *fv_emit_binding_of(const fv_graph *g, int t);
int fv_emit_is_state_io(const fv_graph *g, int t);
int fv_emit_is_frame_io(const fv_graph *g, const fv_window *frame, int t);
const char *fv_emit_isa_enum(fv_conv_isa isa);

/* emit_weights.c */
int fv_emit_s8_conv_fast(const emitter *e, const fv_node *n);
void fv_emit_constants(emitter *e, int ni, char *emitted);

/* emit_layers.c */
void fv_emit_conv_params(emitter *e, const fv_node *n, int ni, const char *indent);
int fv_emit_uk_plane_step(const int64_t d[4], const int64_t y[4]);
void fv_emit_pool_params(FILE *c, const char *indent, const fv_node *n, const int64_t xd[4], const int64_t yd[4]);
void fv_emit_resize_params(FILE *c, const char *indent, const fv_resize_params *p);
int fv_emit_s8_pool_fast(const fv_graph *g, const fv_node *n);
int fv_emit_s8_maxpool_any(const fv_graph *g, const fv_node *n);
const char *fv_emit_binary_name(fv_op op);
void fv_emit_convert_f16(emitter *e, const fv_node *n, const char *indent, const char *x, const char *y,
                        const char *count);
void fv_emit_layer_comment(const emitter *e, const fv_node *n, const char *indent);
void fv_emit_act_decl(emitter *e, const fv_node *n, const char *indent);
void fv_emit_s8_binary_params(emitter *e, const fv_node *n, const char *indent);
void fv_emit_kernel_apply(emitter *e, const fv_node *n, const char *indent, const char *views);
fv_status fv_emit_node(emitter *e, int ni, fv_error *err);

/* emit_model.c: model.c around the layer calls in body, and model.h */
fv_status fv_emit_model_c(emitter *e, FILE *body, fv_error *err);
fv_status fv_emit_model_h(const emitter *e, const char *dir, fv_error *err);

/* emit_skip.c: a chain's skippable bands: out = Relu(Add(x, Mul(y, gate))),
 * and keep[i], whether chain node i still runs in a band whose gate is zero. */
typedef struct fv_skip {
  int mul, gate_input, y_input;  /* the Mul node and its operands */
  int gate_node;                 /* the Clip that makes the gate */
  int check_after;               /* chain position after which the gate is tested */
  char *keep;                    /* per chain node, owned */
} fv_skip;
int fv_skip_find(const fv_graph *g, const fv_tile_chain *ch, fv_skip *s);
void fv_skip_free(fv_skip *s);

/* emit_bands.c */
int fv_emit_band_ok(const emitter *e, const fv_node *n);
fv_status fv_emit_chain(emitter *e, int ci, char *emitted, fv_error *err);

/* emit_files.c */
fv_status fv_emit_make_dirs(const char *path, fv_error *err);
fv_status fv_emit_write_text(const char *dir, const char *name, const char *data, size_t size, fv_error *err);
fv_status fv_emit_copy_embedded(const char *dir, const char *path, fv_error *err);
char *fv_emit_slurp(FILE *f, size_t *size);
fv_status fv_emit_copy_runtime(const emitter *e, const char *dir, fv_error *err);

/* A placeholder @KEY@ of a template and its text; a table of them ends with {NULL}. */
typedef struct fv_template_var {
  const char *key, *value;
} fv_template_var;

/* Writes section `section` of template codegen/templates/<name> to f, each
 * @KEY@ replaced by its value in vars.  A missing section or an unknown key
 * is an error: the binary's templates and its emitter disagree. */
fv_status fv_emit_template(FILE *f, const char *name, const char *section, const fv_template_var *vars, fv_error *err);

/* Writes DIR/<file>: section `file` of template <name>, as fv_emit_template. */
fv_status fv_emit_template_file(const char *dir, const char *file, const char *name, const fv_template_var *vars,
                                fv_error *err);

#endif
