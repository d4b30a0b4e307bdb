/* The graph IR: one representation from ONNX import to code generation.
 * Tensors and nodes live in arrays and refer to each other by index. */
#ifndef FV_CODEGEN_IR_H
#define FV_CODEGEN_IR_H

#include <stdint.h>

#include "fovea/kernels.h"
#include "fovea/status.h"

#define FV_IR_MAX_RANK 8
#define FV_NODE_MAX_INPUTS 16
#define FV_NODE_MAX_OUTPUTS 2

/* The operator table: one row per operator (see ops.def). */
typedef enum fv_op {
#define FV_OP(id, ...) FV_OP_##id,
#include "ops.def"
#undef FV_OP
  FV_OP_COUNT
} fv_op;

/* The trait columns of ops.def, which describes each value. */
typedef enum fv_op_ew { FV_EW_NONE, FV_EW_UNARY, FV_EW_BINARY, FV_EW_COPY } fv_op_ew;
typedef enum fv_op_halo {
  FV_HALO_NONE, FV_HALO_SAME, FV_HALO_WINDOW, FV_HALO_POOL, FV_HALO_S2D, FV_HALO_D2S, FV_HALO_RESIZE, FV_HALO_CONCAT,
  FV_HALO_APPLY  /* input 0 through a centred k x k window (kernel[0], pads[0]), the others row for row */
} fv_op_halo;
typedef enum fv_op_s8_rule {
  FV_S8R_NONE,
  FV_S8R_CONV,          /* int32 accumulation, per-channel requantization */
  FV_S8R_AVGPOOL,       /* one requantization per window cell count */
  FV_S8R_CONCAT,        /* each input requantized to the output's scale */
  FV_S8R_ADD,           /* rescaled sum (Sub: the second operand negated) */
  FV_S8R_MUL,           /* rescaled product */
  FV_S8R_MUL_BY_CONST,  /* Div by a constant: a product with its reciprocal */
  FV_S8R_LUT,           /* a 256-entry table of the float function */
  FV_S8R_LUT_IF_UNARY,  /* LUT once it has one input (Pow with a constant exponent) */
  FV_S8R_PASS,          /* moves values: the output keeps the input's scale */
  FV_S8R_PASS_NEAREST,  /* PASS for nearest resampling only */
  FV_S8R_PAD,           /* PASS, and the pad value quantized */
  FV_S8R_KERNEL_APPLY   /* int8 x int8 products summed in int32, one requantization */
} fv_op_s8_rule;
typedef enum fv_op_family {
  FV_KF_CONV, FV_KF_FOLDED, FV_KF_UNARY, FV_KF_BINARY, FV_KF_POOL, FV_KF_RESIZE, FV_KF_CONCAT, FV_KF_MOVE,
  FV_KF_COPY, FV_KF_VIEW, FV_KF_FOLD, FV_KF_CONVERT, FV_KF_SOFTMAX, FV_KF_KERNEL_APPLY
} fv_op_family;
enum { FV_OPF_CORE = 1, FV_OPF_BATCH1 = 2, FV_OPF_INPLACE = 4, FV_OPF_HOST = 8 };

typedef struct fv_op_traits {
  const char *onnx_name;
  int arity;
  fv_op_ew ew;
  fv_op_halo halo;
  fv_op_s8_rule s8;
  fv_op_family family;
  int cost;
  unsigned flags;
  fv_unary_op unary;
  fv_binary_op binary;
} fv_op_traits;

/* The row of op; FV_OP_COUNT and above read as an operator with no traits. */
const fv_op_traits *fv_op_traits_of(fv_op op);

typedef enum fv_dtype { FV_DTYPE_FLOAT32, FV_DTYPE_INT64 } fv_dtype;

/* The precision a node computes in and its outputs are stored in. */
typedef enum fv_storage { FV_STORE_F32 = 0, FV_STORE_F16, FV_STORE_S8 } fv_storage;

/* Quantization annotations of a tensor (docs/numerics.md). */
typedef struct fv_tensor_quant {
  int has_range;
  float lo, hi;                    /* calibrated float range */
  float scale;                     /* int8: real = scale * (q - zero_point) */
  int32_t zero_point;
} fv_tensor_quant;

struct fv_s8_node;                 /* integer parameters of an int8 node (lower_s8.h) */

typedef struct fv_tensor {
  char *name;
  fv_dtype dtype;
  int rank;                        /* -1 until shape inference */
  int64_t dims[FV_IR_MAX_RANK];
  char *dim_params[FV_IR_MAX_RANK]; /* graph inputs: symbolic dims, else NULL */
  void *data;                      /* constants: float or int64_t values, owned */
  int producer;                    /* node index, -1 for inputs and constants */
  int alias_of;                    /* -1, or a tensor whose buffer this one shares */
  fv_storage storage;              /* set by fv_graph_set_precision */
  fv_tensor_quant q;
} fv_tensor;

/* Per-operator attributes, filled at import from ONNX attributes and, after
 * shape inference, from constant inputs (Resize scales, Pad pads, Slice). */
typedef enum fv_auto_pad { FV_AUTO_PAD_EXPLICIT, FV_AUTO_PAD_SAME_UPPER, FV_AUTO_PAD_SAME_LOWER } fv_auto_pad;

typedef struct fv_attrs {
  int kernel[2], stride[2], dilation[2];
  int pads[4];                     /* top, left, bottom, right */
  fv_auto_pad auto_pad;            /* SAME_*: pads set by shape inference */
  int pool1d;                      /* MaxPool/AveragePool on [N, C, L]: the window is 1 x kernel[1] */
  int ceil_mode, count_include_pad, group;
  float alpha, beta;               /* LeakyRelu/Elu alpha, Clip min/max, Pow exponent */
  int axis;                        /* Concat, Gather, Softmax-free ops */
  int block;                       /* SpaceToDepth/DepthToSpace */
  fv_shuffle_order order;
  fv_resize_mode resize_mode;
  fv_resize_coord coord;
  fv_resize_nearest nearest;
  float scale_h, scale_w;
  int64_t slice_start[4], slice_step[4];
  int64_t pad_before[4];
  float pad_value;
  int perm[FV_IR_MAX_RANK], num_perm;   /* Transpose */
  int64_t ints[FV_IR_MAX_RANK]; int num_ints; /* Unsqueeze/Squeeze axes (opset < 13) */
  int64_t to_dtype;                /* Cast */
} fv_attrs;

typedef struct fv_node {
  fv_op op;
  char *name;
  int num_inputs, num_outputs;
  int inputs[FV_NODE_MAX_INPUTS];  /* -1: optional input absent */
  int outputs[FV_NODE_MAX_OUTPUTS];
  fv_attrs attrs;
  fv_activation act;               /* activation fused into this node */
  fv_op act_op;                    /* operator of the fused activation node */
  char *act_name;                  /* and its name */
  int dead;
  int64_t macs, params;
  fv_storage precision;            /* set by fv_graph_set_precision */
  struct fv_s8_node *s8;           /* owned; set by fv_graph_lower_s8 */
  void (*s8_free)(struct fv_s8_node *);  /* s8's destructor, set with it: the IR frees what
                                          * lowering made without depending on lowering */
  float *f16_weights;              /* owned; fp16-rounded copy of a Conv's weights */
} fv_node;

typedef struct fv_kv { char *key, *value; } fv_kv;
typedef struct fv_state_pair { int input, output; } fv_state_pair;

typedef struct fv_graph {
  char *path;                      /* for messages */
  fv_tensor *tensors; int num_tensors, cap_tensors;
  fv_node *nodes; int num_nodes, cap_nodes;
  int *inputs; int num_inputs;     /* graph inputs, initializers excluded */
  int *outputs; int num_outputs;
  fv_kv *meta; int num_meta;
  fv_state_pair *states; int num_states;
  int64_t opset;
} fv_graph;

const char *fv_op_name(fv_op op);

/* Frees what node n owns (names, int8 parameters, fp16 weights). */
void fv_node_free(fv_node *n);

/* Loads an ONNX file: operators mapped, attributes read, shapes left
 * symbolic.  Every problem is an error naming the file and the node. */
fv_status fv_onnx_load(const char *path, fv_graph *g, fv_error *err);

/* Binds symbolic dims (height, width, height/K...) and explicit input shapes
 * (NULL to keep), infers every shape, folds constants and runs the passes
 * (BatchNorm into Conv, activation fusion, pixel shuffle patterns, layout
 * no-ops, dead nodes), then counts MACs and parameters. */
typedef struct fv_bind {
  int64_t height, width;           /* 0: take from the inputs' static dims */
  int num_shapes;
  const char *const *shape_names;
  const int64_t (*shapes)[4];      /* explicit [N,C,H,W] per named input */
} fv_bind;
fv_status fv_graph_prepare(fv_graph *g, const fv_bind *bind, fv_error *err);

void fv_graph_free(fv_graph *g);

/* An integer graph input (shape, axes, pads, indices) made a constant of the
 * given values and dropped from the inputs, before fv_graph_prepare: how
 * fovea run specializes a model on the values it is given. */
fv_status fv_graph_set_input_value(fv_graph *g, int tensor, int rank, const int64_t *dims, const int64_t *values,
                                   fv_error *err);

int fv_graph_find_tensor(const fv_graph *g, const char *name);
const char *fv_graph_meta(const fv_graph *g, const char *key);
/* Bounds on the sizes a model may give (docs/robustness.md): every dim of a
 * graph input or initializer at most FV_MAX_DIM, every tensor after binding
 * and shape inference at most FV_MAX_ELEMS elements (16 GiB of float32), so
 * element and byte counts stay far from int64 overflow. */
#define FV_MAX_DIM (INT64_C(1) << 30)
#define FV_MAX_ELEMS (INT64_C(1) << 32)
/* The product of t's dims, overflow-checked: INT64_MAX when it overflows
 * (never past FV_MAX_ELEMS in a graph fv_graph_infer accepted). */
int64_t fv_tensor_count(const fv_tensor *t);
/* 0 with *n = the count when no dim is negative (unbound) and the count is at
 * most FV_MAX_ELEMS; -1 otherwise. */
int fv_tensor_count_checked(const fv_tensor *t, int64_t *n);
/* Dims right-aligned to rank 4 (leading 1s): the kernels' view. */
void fv_tensor_dims4(const fv_tensor *t, int64_t d[4]);
/* The tensor whose buffer holds t's values (follows aliases). */
int fv_graph_storage(const fv_graph *g, int t);

/* Internal helpers shared by import and passes. */
int fv_graph_add_tensor(fv_graph *g, const char *name);
int fv_graph_add_node(fv_graph *g, fv_op op, const char *name);
int fv_graph_consumers(const fv_graph *g, int t, int *first_consumer);
int fv_graph_is_output(const fv_graph *g, int t);

#endif
