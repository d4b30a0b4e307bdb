/* Reference kernels: plain scalar code that defines what every operator
 * computes.  Optimized kernels live beside them and must match them.
 * Float tensors are NCHW, batch 1, densely packed. */
#ifndef FOVEA_KERNELS_H
#define FOVEA_KERNELS_H

#include <stddef.h>
#include <stdint.h>

/* Unary operators, also used as the activation fused into a producer. */
typedef enum fv_unary_op {
  FV_UNARY_IDENTITY = 0,
  FV_UNARY_RELU,
  FV_UNARY_LEAKY_RELU, /* alpha: negative slope */
  FV_UNARY_CLIP,       /* [alpha, beta] */
  FV_UNARY_ELU,        /* alpha */
  FV_UNARY_TANH,
  FV_UNARY_SIGMOID,
  FV_UNARY_LOG,
  FV_UNARY_EXP,
  FV_UNARY_POW,        /* x^alpha */
  FV_UNARY_ABS,
  FV_UNARY_SQRT,
  FV_UNARY_NEG,
  FV_UNARY_FLOOR,
} fv_unary_op;

typedef struct fv_activation {
  fv_unary_op op;
  float alpha, beta;
} fv_activation;

float fv_unary_f32(fv_activation act, float x);
void fv_unary_f32_ref(fv_activation act, const float *x, float *y, size_t n);

typedef enum fv_binary_op {
  FV_BINARY_ADD, FV_BINARY_SUB, FV_BINARY_MUL, FV_BINARY_DIV,
  FV_BINARY_MAX, FV_BINARY_MIN, FV_BINARY_POW,
} fv_binary_op;

/* 4-D numpy broadcasting: each input dim is 1 or equal to the output's. */
void fv_binary_f32_ref(fv_binary_op op, const float *a, const int64_t a_dims[4],
                       const float *b, const int64_t b_dims[4], float *y,
                       const int64_t y_dims[4]);

typedef struct fv_conv2d_params {
  int in_c, in_h, in_w;
  int out_c, out_h, out_w;
  int k_h, k_w;
  int stride_h, stride_w;
  int pad_top, pad_left;   /* bottom/right padding is implied by out_h/out_w */
  int dil_h, dil_w;
  fv_activation act;
} fv_conv2d_params;

/* w: [out_c][in_c][k_h][k_w]; bias: [out_c] or NULL. */
void fv_conv2d_f32_ref(const fv_conv2d_params *p, const float *x, const float *w,
                       const float *bias, float *y);
/* Same sums accumulated in double: the checking mode of the float reference. */
void fv_conv2d_f32_acc64_ref(const fv_conv2d_params *p, const float *x, const float *w,
                             const float *bias, float *y);

/* fp16 with a binary16 accumulator: the sum is rounded to binary16 after every
 * multiply-add (ARMv8.2 FMLA on half-precision vectors). x, w, bias hold
 * binary16 values. */
void fv_conv2d_f16acc_ref(const fv_conv2d_params *p, const float *x, const float *w, const float *bias, float *y);

typedef enum fv_pool_kind { FV_POOL_MAX, FV_POOL_AVG } fv_pool_kind;

typedef struct fv_pool2d_params {
  fv_pool_kind kind;
  int c, in_h, in_w, out_h, out_w;
  int k_h, k_w, stride_h, stride_w, pad_top, pad_left;
  int count_include_pad;  /* average pooling: padded cells count as zeros */
} fv_pool2d_params;

void fv_pool2d_f32_ref(const fv_pool2d_params *p, const float *x, float *y);

typedef enum fv_resize_mode { FV_RESIZE_NEAREST, FV_RESIZE_LINEAR } fv_resize_mode;
typedef enum fv_resize_coord {
  FV_COORD_HALF_PIXEL, FV_COORD_PYTORCH_HALF_PIXEL, FV_COORD_ALIGN_CORNERS,
  FV_COORD_ASYMMETRIC, FV_COORD_TF_HALF_PIXEL_FOR_NN,
} fv_resize_coord;
typedef enum fv_resize_nearest {
  FV_NEAREST_ROUND_PREFER_FLOOR, FV_NEAREST_ROUND_PREFER_CEIL, FV_NEAREST_FLOOR, FV_NEAREST_CEIL,
} fv_resize_nearest;

typedef struct fv_resize_params {
  fv_resize_mode mode;
  fv_resize_coord coord;
  fv_resize_nearest nearest;
  int c, in_h, in_w, out_h, out_w;
  float scale_h, scale_w;   /* output / input, as the ONNX Resize defines it */
} fv_resize_params;

void fv_resize_f32_ref(const fv_resize_params *p, const float *x, float *y);

/* Data movement works for any element type: elem is its size in bytes. */

/* Pixel (un)shuffle.  DCR: channel index (by*b + bx)*C + c (ONNX default);
 * CRD: c*b*b + by*b + bx (PyTorch pixel_shuffle / pixel_unshuffle). */
typedef enum fv_shuffle_order { FV_SHUFFLE_DCR, FV_SHUFFLE_CRD } fv_shuffle_order;
void fv_space_to_depth_ref(fv_shuffle_order order, int block, int c, int h, int w, size_t elem,
                           const void *x, void *y);  /* y: [c*b*b][h/b][w/b] */
void fv_depth_to_space_ref(fv_shuffle_order order, int block, int c, int h, int w, size_t elem,
                           const void *x, void *y);  /* x: [c][h][w], y: [c/(b*b)][h*b][w*b] */

/* Rows of a tensor that a buffer holds: rows [row0, row0 + rows) of every
 * channel plane, the planes rows x width elements apart.  A whole tensor is
 * {0, height}; a band buffer of a fused chain holds a few rows
 * (docs/memory-planning.md).  Padding still follows the tensor's full height:
 * a view changes where rows are, never what is computed. */
typedef struct fv_rows_view {
  int row0, rows;
} fv_rows_view;

/* Output rows [oy0, oy1) of the shuffles above, over views (h, w: x's size);
 * x must hold the input rows they read. */
void fv_space_to_depth_rows_ref(fv_shuffle_order order, int block, int c, int h, int w, size_t elem, const void *x,
                                fv_rows_view xv, void *y, fv_rows_view yv, int oy0, int oy1);
void fv_depth_to_space_rows_ref(fv_shuffle_order order, int block, int c, int h, int w, size_t elem, const void *x,
                                fv_rows_view xv, void *y, fv_rows_view yv, int oy0, int oy1);

/* Output rows [oy0, oy1) of fv_pool2d_{f32,f16}_ref and fv_resize_nearest_ref
 * over views, bit for bit the whole-tensor kernels' rows (the same loop: the
 * whole forms are these over {0, in_h} and {0, out_h}); x must hold the input
 * rows they read. */
void fv_pool2d_f32_rows_ref(const fv_pool2d_params *p, const float *x, fv_rows_view xv, float *y, fv_rows_view yv,
                            int oy0, int oy1);
void fv_pool2d_f16_rows_ref(const fv_pool2d_params *p, const uint16_t *x, fv_rows_view xv, uint16_t *y,
                            fv_rows_view yv, int oy0, int oy1);
void fv_resize_nearest_rows_ref(const fv_resize_params *p, size_t elem, const void *x, fv_rows_view xv, void *y,
                                fv_rows_view yv, int oy0, int oy1);

/* Copies x (dims x_dims) into y at offset `offset` along `axis` of y_dims (4-D). */
void fv_concat_part_ref(const void *x, const int64_t x_dims[4], int axis, int64_t offset,
                        void *y, const int64_t y_dims[4], size_t elem);

/* y[i] = x[start + i*step] per axis (4-D, positive steps). */
void fv_slice_ref(const void *x, const int64_t x_dims[4], const int64_t start[4],
                  const int64_t step[4], void *y, const int64_t y_dims[4], size_t elem);

/* Constant padding with the element *value: y_dims = x_dims + before + after. */
void fv_pad_ref(const void *x, const int64_t x_dims[4], const int64_t before[4],
                const void *value, void *y, const int64_t y_dims[4], size_t elem);

/* --- int8 (docs/numerics.md) ------------------------------------------------- */
#include "fovea/fixedpoint.h"

typedef struct fv_conv2d_s8_params {
  fv_conv2d_params geom;        /* geom.act is not used: it is in the bounds and rq_neg */
  int32_t in_zp, out_zp;
  int32_t out_min, out_max;     /* clamp after adding out_zp */
  const int32_t *bias;          /* [out_c], at scale_in * scale_w[o] */
  const fv_requant *rq_pos;     /* [out_c], for acc >= 0 */
  const fv_requant *rq_neg;     /* [out_c], for acc < 0 (leaky ReLU); may equal rq_pos */
} fv_conv2d_s8_params;

/* w: [out_c][in_c][k_h][k_w] symmetric int8. */
void fv_conv2d_s8_ref(const fv_conv2d_s8_params *p, const int8_t *x, const int8_t *w, int8_t *y);

/* y = clamp(out_zp + requant(x - in_zp)): a change of scale (Concat inputs). */
void fv_requantize_s8_ref(const int8_t *x, size_t n, int32_t in_zp, fv_requant rq, int32_t out_zp,
                          int8_t *y);

typedef struct fv_add_s8_params {
  int32_t a_zp, b_zp, out_zp;
  int32_t ka, kb, n;            /* out = zp + ((a-zpa)*ka + (b-zpb)*kb + 2^(n-1)) >> n */
  int32_t out_min, out_max;
} fv_add_s8_params;
void fv_add_s8_ref(const fv_add_s8_params *p, const int8_t *a, const int64_t a_dims[4], const int8_t *b,
                   const int64_t b_dims[4], int8_t *y, const int64_t y_dims[4]);

typedef struct fv_mul_s8_params {
  int32_t a_zp, b_zp, out_zp;
  fv_requant rq;                /* sa * sb / so */
  int32_t out_min, out_max;
} fv_mul_s8_params;
void fv_mul_s8_ref(const fv_mul_s8_params *p, const int8_t *a, const int64_t a_dims[4], const int8_t *b,
                   const int64_t b_dims[4], int8_t *y, const int64_t y_dims[4]);

/* Any unary function as a table indexed by q + 128. */
void fv_lut_s8_ref(const int8_t table[256], const int8_t *x, int8_t *y, size_t n);

/* Max pooling passes q through (out_zp ignored); average pooling requantizes
 * sum(q - in_zp) with rq_by_count[count - 1]. */
void fv_pool2d_s8_ref(const fv_pool2d_params *p, int32_t in_zp, const fv_requant *rq_by_count,
                      int32_t out_zp, const int8_t *x, int8_t *y);

/* Nearest resizing for any element size (int8 passes q through). */
void fv_resize_nearest_ref(const fv_resize_params *p, size_t elem, const void *x, void *y);
/* Index of the source row/column of output index i (nearest mode). */
int fv_resize_nearest_source(const fv_resize_params *p, int i, int in_len, int out_len, float scale);

/* Float graph inputs, before any node reads them (every precision, the
 * interpreter and generated code alike; docs/numerics.md "Graph inputs"):
 * values clamped to [-FV_INPUT_LIMIT, FV_INPUT_LIMIT] (+-Inf too); NaN passes
 * to the float input stage, and every edge into fp16 or int8 maps it to 0.
 * 2^10 is far above every input's domain (radiance, albedo, normals, depth in
 * metres, roughness, focus, aperture) and low enough that no zoo model's
 * float path overflows on inputs at the limit.  y may be x.  Returns how many
 * values it clamped. */
#define FV_INPUT_LIMIT 1024.0f
size_t fv_sanitize_f32_ref(const float *x, size_t n, float *y);

/* The model's edges: sanitising quantization (NaN -> 0, clamp to the
 * calibrated [lo, hi], which is also the int8 range) and dequantization. */
void fv_quantize_s8_ref(const float *x, size_t n, float scale, int32_t zp, int8_t *y);
void fv_dequantize_s8_ref(const int8_t *x, size_t n, float scale, int32_t zp, float *y);

/* --- fp16 over binary16 storage (docs/numerics.md) -------------------------------
 * x, y (and a, b) are uint16_t binary16 bit patterns.  Each is its fp32
 * counterpart above on the widened values, then one rounding to binary16
 * (nearest even, saturating at +-65504): the same loops, the same order. */
void fv_unary_f16_ref(fv_activation act, const uint16_t *x, uint16_t *y, size_t n);
float fv_binary_f32(fv_binary_op op, float a, float b);  /* one element of fv_binary_f32_ref */
void fv_binary_f16_ref(fv_binary_op op, const uint16_t *a, const int64_t a_dims[4], const uint16_t *b,
                       const int64_t b_dims[4], uint16_t *y, const int64_t y_dims[4]);
void fv_pool2d_f16_ref(const fv_pool2d_params *p, const uint16_t *x, uint16_t *y);
void fv_resize_f16_ref(const fv_resize_params *p, const uint16_t *x, uint16_t *y);  /* nearest: fv_resize_nearest_ref, elem 2 */
/* Precision changes between int8 and fp16: through float, as the interpreter does. */
void fv_dequantize_s8_f16_ref(const int8_t *x, size_t n, float scale, int32_t zp, uint16_t *y);
void fv_quantize_f16_s8_ref(const uint16_t *x, size_t n, float scale, int32_t zp, int8_t *y);

#endif
