/* Optimized kernels for the layers around the convolutions (docs/kernels.md,
 * "Elementwise and data-movement kernels"): one file per operation and ISA,
 * XNNPACK style, named fv_<op>_<isa>.
 *
 *   ref     portable C (every target): the reference kernel itself
 *           (fovea/kernels.h, <op>_ref.c) where the entry point has the
 *           reference's signature: requantize, lut, quantize, dequantize,
 *           unary, sanitize, space/depth_to_space
 *   scalar  portable C (every target)       <op>_scalar.c, only for the
 *           entry points no reference has: the flat Add and binary forms
 *           (steps 1 or 0 in place of broadcast dims), the 2x2 max pooling
 *           and the resize by 2; each checked against the general reference
 *   avx2    __AVX2__                        <op>_avx2.c
 *   avx512  __AVX512F__ && __AVX512BW__ (+ __AVX512VBMI__ for the table lookups)
 *                                           <op>_avx512.c
 *   neon    __ARM_NEON (int8 kernels also on ARMv7; float kernels on AArch64
 *           only: ARMv7 NEON flushes subnormals, so there the float ones are
 *           the portable code; the sanitising clamp, only compares and
 *           selects, also on ARMv7)         <op>_neon.c
 *
 * One portable implementation per entry point: every function exists on every
 * target, and where its file's guard fails it calls the portable one (ref or
 * scalar), so a generated program needs the portable file and the one
 * <op>_<isa>.c of its board.  Vector loops leave their tails to the portable
 * code too.
 *
 * Results: int8 bit for bit the reference kernels' (fv_requantize_s8_ref,
 * fv_lut_s8_ref, fv_add_s8_ref, fv_pool2d_s8_ref max (any window), fv_resize_nearest_ref,
 * fv_quantize_s8_ref, fv_dequantize_s8_ref); float bit for bit
 * fv_binary_f32_ref, fv_unary_f32_ref and fv_sanitize_f32_ref (the same IEEE operations per element,
 * no contraction, NaN and signed zeros as the reference treats them).
 * Work is split by the caller: element ranges for the elementwise kernels,
 * ranges of output rows r = channel * out_h + oy for pooling and resize. */
#ifndef FV_UKERNELS_H
#define FV_UKERNELS_H

#include <stddef.h>
#include <stdint.h>

#include "fovea/kernels.h"

/* The entry points with a scalar tier of their own (no reference has their form). */
#define FV_UKERNEL_FLAT_DECL(isa)                                                                                 \
  /* fv_add_s8_ref on n elements; a_step/b_step 1 (a tensor) or 0 (one value, broadcast) */                    \
  void fv_add_s8_##isa(const fv_add_s8_params *p, const int8_t *a, int a_step, const int8_t *b, int b_step,       \
                       int8_t *y, size_t n);                                                                     \
  /* max pooling, any window, stride and padding fv_pool2d_s8_ref takes (maxpool_s8.h): rows [r0, r1) of     \
   * c * out_h */                                                                                              \
  void fv_maxpool_s8_##isa(const fv_pool2d_params *p, const int8_t *x, int8_t *y, int r0, int r1);              \
  /* max pooling, 2x2 window, stride 2, no padding, out = floor(in / 2): rows [r0, r1) of c * out_h */          \
  void fv_maxpool2x2_s8_##isa(const int8_t *x, int in_h, int in_w, int8_t *y, int out_h, int out_w, int r0,     \
                              int r1);                                                                           \
  /* nearest resize by exactly 2 (y[oy][ox] = x[oy/2][ox/2]): output rows [r0, r1) of c * 2 in_h */             \
  void fv_resize2x_s8_##isa(const int8_t *x, int in_h, int in_w, int8_t *y, int r0, int r1);                    \
  /* the two above over views (fv_rows_view): output rows [oy0, oy1) of c channels */                           \
  void fv_maxpool2x2_s8_rows_##isa(const int8_t *x, fv_rows_view xv, int in_w, int8_t *y, fv_rows_view yv,       \
                                   int out_w, int c, int oy0, int oy1);                                          \
  void fv_resize2x_s8_rows_##isa(const int8_t *x, fv_rows_view xv, int in_w, int8_t *y, fv_rows_view yv, int c, \
                                 int oy0, int oy1);                                                              \
  /* fv_binary_f32_ref for ADD, SUB, MUL, DIV, MAX, MIN on n elements (steps as fv_add_s8) */                  \
  void fv_binary_f32_##isa(fv_binary_op op, const float *a, int a_step, const float *b, int b_step, float *y,    \
                           size_t n);

/* Every entry point, for a vector ISA; the portable form of those below is the
 * reference kernel (fovea/kernels.h). */
#define FV_UKERNEL_DECL(isa)                                                                                      \
  FV_UKERNEL_FLAT_DECL(isa)                                                                                       \
  /* y = clamp(out_zp + requant(x - in_zp, rq), -128, 127): Concat's change of scale */                         \
  void fv_requantize_s8_##isa(const int8_t *x, size_t n, int32_t in_zp, fv_requant rq, int32_t out_zp, int8_t *y); \
  /* y = table[x + 128] (int8 unary operators) */                                                                \
  void fv_lut_s8_##isa(const int8_t table[256], const int8_t *x, int8_t *y, size_t n);                           \
  /* fv_quantize_s8_ref / fv_dequantize_s8_ref; scale finite and > 0 */                                          \
  void fv_quantize_s8_##isa(const float *x, size_t n, float scale, int32_t zp, int8_t *y);                      \
  void fv_dequantize_s8_##isa(const int8_t *x, size_t n, float scale, int32_t zp, float *y);                    \
  /* fv_unary_f32_ref: IDENTITY, RELU, LEAKY_RELU, CLIP, ABS, NEG vectorized; the rest per element */           \
  void fv_unary_f32_##isa(fv_activation act, const float *x, float *y, size_t n);                              \
  /* fv_sanitize_f32_ref (the graph-input clamp), y == x allowed; returns the count clamped */                   \
  size_t fv_sanitize_f32_##isa(const float *x, size_t n, float *y);

FV_UKERNEL_FLAT_DECL(scalar)
FV_UKERNEL_DECL(avx2)
FV_UKERNEL_DECL(avx512)
FV_UKERNEL_DECL(neon)

/* Pixel (un)shuffle: the reference (shuffle_ref.c, typed element copies) is the
 * portable form; SpaceToDepth by 2 of 4-byte elements also vectorized
 * (shuffle_<isa>.c), the rest the reference */
void fv_space_to_depth_avx2(fv_shuffle_order order, int block, int c, int h, int w, size_t elem, const void *x, void *y);
void fv_space_to_depth_avx512(fv_shuffle_order order, int block, int c, int h, int w, size_t elem, const void *x, void *y);
void fv_space_to_depth_neon(fv_shuffle_order order, int block, int c, int h, int w, size_t elem, const void *x, void *y);

/* The row-view forms, one channel at a time through the whole-tensor kernel k
 * of the same ISA: the band's rows of a channel are a tensor of one channel
 * (pooling reads input rows [2 oy0, 2 oy1), resizing rows [oy0/2, (oy1-1)/2 + 1)). */
typedef void fv_maxpool2x2_s8_fn(const int8_t *x, int in_h, int in_w, int8_t *y, int out_h, int out_w, int r0, int r1);
typedef void fv_resize2x_s8_fn(const int8_t *x, int in_h, int in_w, int8_t *y, int r0, int r1);

static inline void fv_maxpool2x2_s8_rows_with(fv_maxpool2x2_s8_fn *k, const int8_t *x, fv_rows_view xv, int in_w,
                                              int8_t *y, fv_rows_view yv, int out_w, int c, int oy0, int oy1) {
  if (oy0 >= oy1) return;
  for (int ch = 0; ch < c; ch++)
    k(x + ((size_t)ch * xv.rows + (size_t)(2 * oy0 - xv.row0)) * in_w, 2 * (oy1 - oy0), in_w,
      y + ((size_t)ch * yv.rows + (size_t)(oy0 - yv.row0)) * out_w, oy1 - oy0, out_w, 0, oy1 - oy0);
}

static inline void fv_resize2x_s8_rows_with(fv_resize2x_s8_fn *k, const int8_t *x, fv_rows_view xv, int in_w,
                                            int8_t *y, fv_rows_view yv, int c, int oy0, int oy1) {
  for (int ch = 0; ch < c; ch++) {
    const int8_t *xc = x + (size_t)ch * xv.rows * in_w;
    int8_t *yc = y + (size_t)ch * yv.rows * 2 * in_w;
    int a = oy0;
    if ((a & 1) && a < oy1) {  /* an odd first row: the second of its pair, alone */
      k(xc + (size_t)(a / 2 - xv.row0) * in_w, 1, in_w, yc + (size_t)(a - yv.row0) * 2 * in_w, 0, 1);
      a++;
    }
    if (a < oy1)  /* from an even row: pairs, the last one maybe half */
      k(xc + (size_t)(a / 2 - xv.row0) * in_w, (oy1 - a + 1) / 2, in_w, yc + (size_t)(a - yv.row0) * 2 * in_w, 0, oy1 - a);
  }
}

/* One entry of a requantization table: the reference's clamp(out_zp + requant(q - in_zp)),
 * for all 256 inputs, also those absent from the data; exact in 64 bits for every
 * multiplier (fv_requantize_clamp_s8), as fv_requantize_s8_ref.  The 32-bit vector
 * forms take only n in fv_rq32_ok (M < 2^14), where nothing overflows. */
static inline int8_t fv_requantize_s8_entry(int32_t q, int32_t in_zp, fv_requant rq, int32_t out_zp) {
  return fv_requantize_clamp_s8(q - in_zp, rq, out_zp, -128, 127);
}

/* Whether the binary kernels take op (POW stays with the reference). */
static inline int fv_binary_f32_fast_op(fv_binary_op op) { return op != FV_BINARY_POW; }

/* The 32-bit form of the int8 requantizations, used by the vector kernels
 * (the portable code is the reference's int64 arithmetic and takes any n).
 * With k = kh * 2^16 + kl (kh = k >> 16, kl in [0, 2^16)) and |d| <= 255:
 *   (d*k + 2^(n-1)) >> n  =  (d*kh + ((d*kl) >> 16) + 2^(n-17)) >> (n - 16)   for 17 <= n <= 40,
 * and for two terms (Add) the same with H = da*kah + db*kbh, L = da*kal + db*kbl;
 * |H| < 2^24, |L| < 2^25, so every intermediate fits in int32. */
static inline int fv_rq32_ok(int32_t n) { return n >= 17 && n <= 40; }

#endif
