#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fovea/fp16.h"
#include "interp.h"
#include "../codegen/lower_s8.h"
#include "../codegen/node_params.h"
#include "../codegen/shape.h"
#include "../runtime/kernels/conv2d_s8.h"
#include "../runtime/kernels/kernel_apply.h"
#include "../runtime/kernels/softmax_f32.h"
#include "../runtime/kernels/ukernels.h"

/* --- int8 boundary kernels: the SIMD ukernels (bit-exact with the references)
 * where the build has them and cpuid says this CPU runs them ------------------- */

static int simd_level(const fv_interp *in) {  /* 2: AVX-512 F/BW/VL, 1: AVX2, 0: scalar */
  if (in->reference_kernels) return 0;
#if defined(__x86_64__) && defined(__AVX512F__) && defined(__AVX512BW__) && defined(__AVX512VL__)
  if (fv_conv_cpu_has(FV_ISA_AVX512VNNI)) return 2;
#endif
#if defined(__x86_64__) && defined(__AVX2__)
  if (fv_conv_cpu_has(FV_ISA_AVX2)) return 1;
#endif
  return 0;
}

static void requantize_s8(const fv_interp *in, const int8_t *x, size_t n, int32_t in_zp, fv_requant rq, int32_t out_zp, int8_t *y) {
  switch (simd_level(in)) {
#if defined(__x86_64__)
  case 2: fv_requantize_s8_avx512(x, n, in_zp, rq, out_zp, y); return;
  case 1: fv_requantize_s8_avx2(x, n, in_zp, rq, out_zp, y); return;
#endif
  default: fv_requantize_s8_ref(x, n, in_zp, rq, out_zp, y); return;
  }
}

static void quantize_s8(const fv_interp *in, const float *x, size_t n, float scale, int32_t zp, int8_t *y) {
  if (!(scale > 0 && isfinite(scale))) {  /* outside the ukernels' contract */
    fv_quantize_s8_ref(x, n, scale, zp, y);
    return;
  }
  switch (simd_level(in)) {
#if defined(__x86_64__)
  case 2: fv_quantize_s8_avx512(x, n, scale, zp, y); return;
  case 1: fv_quantize_s8_avx2(x, n, scale, zp, y); return;
#endif
  default: fv_quantize_s8_ref(x, n, scale, zp, y); return;
  }
}

/* int8 max pooling (any window), batch 1: the whole tensor, rows [0, c * out_h) */
static void maxpool_s8(const fv_interp *in, const fv_pool2d_params *p, const int8_t *x, int8_t *y) {
  switch (simd_level(in)) {
#if defined(__x86_64__)
  case 2: fv_maxpool_s8_avx512(p, x, y, 0, p->c * p->out_h); return;
  case 1: fv_maxpool_s8_avx2(p, x, y, 0, p->c * p->out_h); return;
#endif
  default: fv_pool2d_s8_ref(p, 0, NULL, 0, x, y); return;
  }
}

static void dequantize_s8(const fv_interp *in, const int8_t *x, size_t n, float scale, int32_t zp, float *y) {
  if (!(scale > 0 && isfinite(scale))) {  /* outside the ukernels' contract */
    fv_dequantize_s8_ref(x, n, scale, zp, y);
    return;
  }
  switch (simd_level(in)) {
#if defined(__x86_64__)
  case 2: fv_dequantize_s8_avx512(x, n, scale, zp, y); return;
  case 1: fv_dequantize_s8_avx2(x, n, scale, zp, y); return;
#endif
  default: fv_dequantize_s8_ref(x, n, scale, zp, y); return;
  }
}

/* --- float elementwise kernels: the SIMD ukernels, bit for bit the references --- */

static size_t sanitize_f32(const fv_interp *in, float *x, size_t n) {
  switch (simd_level(in)) {
#if defined(__x86_64__)
  case 2: return fv_sanitize_f32_avx512(x, n, x);
  case 1: return fv_sanitize_f32_avx2(x, n, x);
#endif
  default: return fv_sanitize_f32_ref(x, n, x);
  }
}

static void unary_f32(const fv_interp *in, fv_activation act, const float *x, float *y, size_t n) {
  switch (simd_level(in)) {
#if defined(__x86_64__)
  case 2: fv_unary_f32_avx512(act, x, y, n); return;
  case 1: fv_unary_f32_avx2(act, x, y, n); return;
#endif
  default: fv_unary_f32_ref(act, x, y, n); return;
  }
}

/* Step of an operand in the flat form: 1 the output's shape, 0 one value, -1 another broadcast. */
static int flat_step(const int64_t d[4], const int64_t yd[4]) {
  if (d[0] == yd[0] && d[1] == yd[1] && d[2] == yd[2] && d[3] == yd[3]) return 1;
  return d[0] * d[1] * d[2] * d[3] == 1 ? 0 : -1;
}

static void binary_f32(const fv_interp *in, fv_binary_op op, const float *a, const int64_t ad[4], const float *b,
                       const int64_t bd[4], float *y, const int64_t yd[4]) {
  int sa = flat_step(ad, yd), sb = flat_step(bd, yd);
  size_t n = (size_t)(yd[0] * yd[1] * yd[2] * yd[3]);
  if (sa >= 0 && sb >= 0 && fv_binary_f32_fast_op(op)) switch (simd_level(in)) {
#if defined(__x86_64__)
    case 2: fv_binary_f32_avx512(op, a, sa, b, sb, y, n); return;
    case 1: fv_binary_f32_avx2(op, a, sa, b, sb, y, n); return;
#endif
    default: break;
    }
  fv_binary_f32_ref(op, a, ad, b, bd, y, yd);
}

static void lut_s8(const fv_interp *in, const int8_t table[256], const int8_t *x, int8_t *y, size_t n) {
#if defined(__x86_64__)
  if (simd_level(in) == 2) {  /* the VBMI table lookup where the build has it, else the reference */
    fv_lut_s8_avx512(table, x, y, n);
    return;
  }
#endif
  fv_lut_s8_ref(table, x, y, n);
}

static void add_s8(const fv_interp *in, const fv_add_s8_params *p, const int8_t *a, const int64_t ad[4], const int8_t *b,
                   const int64_t bd[4], int8_t *y, const int64_t yd[4]) {
  int sa = flat_step(ad, yd), sb = flat_step(bd, yd);
  size_t n = (size_t)(yd[0] * yd[1] * yd[2] * yd[3]);
  if (sa >= 0 && sb >= 0) switch (simd_level(in)) {
#if defined(__x86_64__)
    case 2: fv_add_s8_avx512(p, a, sa, b, sb, y, n); return;
    case 1: fv_add_s8_avx2(p, a, sa, b, sb, y, n); return;
#endif
    default: break;
    }
  fv_add_s8_ref(p, a, ad, b, bd, y, yd);
}

/* A convolution node's packed weights for the best kernel this CPU runs. */
struct fv_interp_conv {
  int tried;       /* packing was attempted (it may have been declined) */
  fv_conv_isa isa;
  void *packed;    /* NULL: run the scalar reference */
};

static size_t storage_size(fv_storage s) { return s == FV_STORE_S8 ? 1 : sizeof(float); }

static int keeps_buffer(const fv_graph *g, int t) {
  for (int i = 0; i < g->num_inputs; i++)
    if (g->inputs[i] == t) return 1;
  return fv_graph_is_output(g, t);
}

static size_t count(const fv_graph *g, int t) { return (size_t)fv_tensor_count(&g->tensors[t]); }

/* --- buffers: planned once, kept across frames ------------------------------------ */

struct fv_interp_slot {
  size_t bytes;  /* the largest tensor placed in it */
  void *data;    /* allocated on first use */
  int busy;      /* while planning: the tensor in it is still to be read */
};

/* A node's temporary k (converted input, rescaled part), grown to at least bytes and kept. */
static void *temp_buffer(fv_interp *in, int k, size_t bytes) {
  if (bytes > in->temp_bytes[k] || !in->temps[k]) {
    void *b = malloc(bytes ? bytes : 1);
    if (!b) return NULL;
    free(in->temps[k]);
    in->temps[k] = b;
    in->temp_bytes[k] = bytes;
  }
  return in->temps[k];
}

/* The free slot that fits bytes best (the largest free one, grown, if none fits); a new one if all are busy. */
static int pick_slot(fv_interp *in, size_t bytes) {
  int best = -1;
  for (int s = 0; s < in->num_slots; s++) {
    const struct fv_interp_slot *c = &in->slots[s];
    if (c->busy) continue;
    if (best < 0) best = s;
    const struct fv_interp_slot *b = &in->slots[best];
    int fits = c->bytes >= bytes, best_fits = b->bytes >= bytes;
    if (fits ? !best_fits || c->bytes < b->bytes : !best_fits && c->bytes > b->bytes) best = s;
  }
  if (best < 0) best = in->num_slots++;
  if (in->slots[best].bytes < bytes) in->slots[best].bytes = bytes;
  in->slots[best].busy = 1;
  return best;
}

/* Places every node output that is read only inside the run (produced, then last
 * read by a later node) in a slot no live tensor holds; needs last_use. */
static int plan_slots(fv_interp *in) {
  const fv_graph *g = in->g;
  in->slot_of = malloc((size_t)g->num_tensors * sizeof *in->slot_of);
  in->slots = calloc((size_t)g->num_nodes + 1, sizeof *in->slots);
  if (!in->slot_of || !in->slots) return -1;
  for (int t = 0; t < g->num_tensors; t++) in->slot_of[t] = -1;
  for (int i = 0; i < g->num_nodes; i++) {
    const fv_node *n = &g->nodes[i];
    if (n->dead) continue;
    int t = n->outputs[0];
    if (!in->bufs[t] && in->slot_of[t] < 0 && in->last_use[t] > i && in->last_use[t] < g->num_nodes)
      in->slot_of[t] = pick_slot(in, (count(g, t) + 1) * storage_size(g->tensors[t].storage));
    for (int k = 0; k < n->num_inputs; k++) {
      int u = n->inputs[k];
      if (u >= 0 && in->last_use[u] == i && in->slot_of[u] >= 0) in->slots[in->slot_of[u]].busy = 0;
    }
  }
  return 0;
}

/* The buffer of node output t: its slot's, or one of its own; NULL when out of memory. */
static void *output_buffer(fv_interp *in, int t) {
  if (in->bufs[t]) return in->bufs[t];
  int s = in->slot_of[t];
  if (s < 0) return in->bufs[t] = malloc((count(in->g, t) + 1) * storage_size(in->g->tensors[t].storage));
  if (!in->slots[s].data) in->slots[s].data = malloc(in->slots[s].bytes);
  return in->bufs[t] = in->slots[s].data;
}

/* After the node that reads t last: the slot's buffer stays for the next tensor. */
static void release_buffer(fv_interp *in, int t) {
  if (in->slot_of[t] < 0) free(in->bufs[t]);
  in->bufs[t] = NULL;
}

fv_status fv_interp_init(fv_interp *in, const fv_graph *g, fv_precision p, fv_error *err) {
  memset(in, 0, sizeof *in);
  in->g = g;
  in->precision = p;
  in->bufs = calloc((size_t)g->num_tensors, sizeof *in->bufs);
  in->num_bufs = g->num_tensors;
  in->last_use = malloc((size_t)g->num_tensors * sizeof *in->last_use);
  in->convs = calloc((size_t)g->num_nodes + 1, sizeof *in->convs);
  in->num_convs = g->num_nodes;
  if (!in->bufs || !in->last_use || !in->convs) {
    fv_interp_free(in);
    return fv_fail(err, FV_ERR_NOMEM, "%s: out of memory", g->path);
  }
  for (int t = 0; t < g->num_tensors; t++) in->last_use[t] = keeps_buffer(g, t) ? g->num_nodes : -1;
  for (int n = 0; n < g->num_nodes; n++) {
    if (g->nodes[n].dead) continue;
    for (int k = 0; k < g->nodes[n].num_inputs; k++) {
      int t = g->nodes[n].inputs[k];
      if (t >= 0 && in->last_use[t] < n) in->last_use[t] = n;
    }
  }
  for (int i = 0; i < g->num_inputs; i++) {
    int t = g->inputs[i];
    in->bufs[t] = calloc(count(g, t) + 1, storage_size(g->tensors[t].storage));
    if (!in->bufs[t]) {
      fv_interp_free(in);
      return fv_fail(err, FV_ERR_NOMEM, "%s: input \"%s\": out of memory", g->path, g->tensors[t].name);
    }
  }
  if (plan_slots(in)) {
    fv_interp_free(in);
    return fv_fail(err, FV_ERR_NOMEM, "%s: out of memory", g->path);
  }
  fv_interp_reset_state(in);
  return FV_OK;
}

float *fv_interp_buffer(fv_interp *in, int tensor) {
  const fv_tensor *t = &in->g->tensors[tensor];
  if (t->data) return t->data;
  return t->storage == FV_STORE_S8 ? NULL : in->bufs[tensor];
}

void fv_interp_read(fv_interp *in, int tensor, float *dst) {
  const fv_tensor *t = &in->g->tensors[tensor];
  size_t n = count(in->g, tensor);
  if (t->storage == FV_STORE_S8) dequantize_s8(in, in->bufs[tensor], n, t->q.scale, t->q.zero_point, dst);
  else memcpy(dst, fv_interp_buffer(in, tensor), n * sizeof *dst);
}

void fv_interp_write(fv_interp *in, int tensor, const float *src) {
  const fv_tensor *t = &in->g->tensors[tensor];
  size_t n = count(in->g, tensor);
  if (t->storage == FV_STORE_S8) {
    quantize_s8(in, src, n, t->q.scale, t->q.zero_point, in->bufs[tensor]);
    return;
  }
  memcpy(in->bufs[tensor], src, n * sizeof *src);
  if (t->storage == FV_STORE_F16) in->f16_saturated += fv_round_f16_ref(in->bufs[tensor], n);
}

void fv_interp_carry_state(fv_interp *in) {
  const fv_graph *g = in->g;
  for (int i = 0; i < g->num_states; i++) {
    int a = g->states[i].input, b = g->states[i].output;
    memcpy(in->bufs[a], in->bufs[b], count(g, a) * storage_size(g->tensors[a].storage));
  }
}

void fv_interp_reset_state(fv_interp *in) {
  const fv_graph *g = in->g;
  for (int i = 0; i < g->num_states; i++) {
    int t = g->states[i].input;
    if (g->tensors[t].storage == FV_STORE_S8) memset(in->bufs[t], (int8_t)g->tensors[t].q.zero_point, count(g, t));
    else memset(in->bufs[t], 0, count(g, t) * sizeof(float));
  }
}

/* --- optimized convolutions --------------------------------------------------------- */

static void *alloc_aligned(size_t bytes) {
  return aligned_alloc(FV_CONV_ALIGN, fv_conv_align_up(bytes ? bytes : 1, FV_CONV_ALIGN));
}

/* The shared scratch, grown to at least bytes; 0, or -1 when out of memory. */
static int reserve_scratch(fv_interp *in, size_t bytes) {
  if (bytes <= in->scratch_bytes) return 0;
  void *s = alloc_aligned(bytes);
  if (!s) return -1;
  free(in->scratch);
  in->scratch = s;
  in->scratch_bytes = bytes;
  return 0;
}

/* The node's packed convolution, packed on first use; NULL runs the reference
 * (reference_kernels set, no faster kernel on this CPU, parameters outside what
 * the kernels handle exactly, or out of memory). */
static const struct fv_interp_conv *conv_packed(fv_interp *in, const fv_node *n, const fv_conv2d_s8_params *ps8,
                                                const fv_conv2d_params *pf, const float *w, const float *bias) {
  int i = (int)(n - in->g->nodes);
  if (in->reference_kernels || i < 0 || i >= in->num_convs) return NULL;
  struct fv_interp_conv *c = &in->convs[i];
  if (!c->tried) {
    c->tried = 1;
    c->isa = ps8 ? fv_conv2d_s8_best_isa() : fv_conv2d_f32_best_isa();
    size_t bytes = ps8 ? fv_conv2d_s8_packed_size(c->isa, &ps8->geom) : fv_conv2d_f32_packed_size(c->isa, pf);
    if (c->isa != FV_ISA_REF && bytes && (c->packed = alloc_aligned(bytes))) {
      int rc = ps8 ? fv_conv2d_s8_pack(c->isa, ps8, n->s8->weights, c->packed)
                   : fv_conv2d_f32_pack(c->isa, pf, w, bias, c->packed);
      if (rc) {
        free(c->packed);
        c->packed = NULL;
      }
    }
  }
  if (!c->packed) return NULL;
  size_t need = ps8 ? fv_conv2d_s8_scratch_size(c->isa, &ps8->geom, ps8->geom.out_h)
                    : fv_conv2d_f32_scratch_size(c->isa, pf, pf->out_h);
  return reserve_scratch(in, need) ? NULL : c;
}

/* --- float kernels (fp32, and fp16 on binary16-rounded values) ----------------- */

static fv_binary_op binary_op(fv_op op) { return fv_op_traits_of(op)->binary; }

static void dims_of(const fv_graph *g, int t, int64_t d[4]) { fv_tensor_dims4(&g->tensors[t], d); }

/* Data movement is the same for every element type. */
static int run_movement(const fv_graph *g, const fv_node *n, const void *const *ins, void *y, size_t elem,
                        const void *pad_value) {
  int64_t xd[4], yd[4];
  dims_of(g, n->inputs[0], xd);
  dims_of(g, n->outputs[0], yd);
  switch (n->op) {
  case FV_OP_SPACE_TO_DEPTH:
    fv_space_to_depth_ref(n->attrs.order, n->attrs.block, (int)xd[1], (int)xd[2], (int)xd[3], elem, ins[0], y);
    return 1;
  case FV_OP_DEPTH_TO_SPACE:
    fv_depth_to_space_ref(n->attrs.order, n->attrs.block, (int)xd[1], (int)xd[2], (int)xd[3], elem, ins[0], y);
    return 1;
  case FV_OP_SLICE: fv_slice_ref(ins[0], xd, n->attrs.slice_start, n->attrs.slice_step, y, yd, elem); return 1;
  case FV_OP_PAD: fv_pad_ref(ins[0], xd, n->attrs.pad_before, pad_value, y, yd, elem); return 1;
  case FV_OP_IDENTITY: memcpy(y, ins[0], count(g, n->outputs[0]) * elem); return 1;
  case FV_OP_MAXPOOL: return 0;
  case FV_OP_RESIZE:
  case FV_OP_UPSAMPLE:
    if (n->attrs.resize_mode != FV_RESIZE_NEAREST) return 0;
    {
      fv_resize_params p;
      fv_node_resize_params(n, xd, yd, &p);
      fv_resize_nearest_ref(&p, elem, ins[0], y);
    }
    return 1;
  default: return 0;
  }
}

static void run_node_f32(fv_interp *in, const fv_node *n, const float *const *ins, float *y) {
  const fv_graph *g = in->g;
  const float *x = ins[0];
  int64_t xd[4], yd[4];
  dims_of(g, n->inputs[0], xd);
  dims_of(g, n->outputs[0], yd);
  size_t ny = count(g, n->outputs[0]);
  if (run_movement(g, n, (const void *const *)ins, y, sizeof *y, &n->attrs.pad_value)) return;
  switch (n->op) {
  case FV_OP_CONV: {
    fv_conv2d_params p;
    fv_node_conv_params(g, n, &p);
    const float *bias = n->num_inputs > 2 && n->inputs[2] >= 0 ? ins[2] : NULL;
    /* fp16 nodes: products of binary16 values are exact in fp32, so the fused
     * multiply-adds of the f32 kernels round exactly as the reference does */
    const struct fv_interp_conv *c = NULL;
    if ((in->precision == FV_PRECISION_FP32 && n->precision == FV_STORE_F16) || in->precision == FV_PRECISION_FP32_FAST)
      c = conv_packed(in, n, NULL, &p, ins[1], bias);
    if (c && !fv_conv2d_f32_run(c->isa, &p, c->packed, x, y, 0, p.out_h, in->scratch)) break;
    if (in->precision == FV_PRECISION_FP32_ACC64) fv_conv2d_f32_acc64_ref(&p, x, ins[1], bias, y);
    else if (in->precision == FV_PRECISION_F16_ACC16 && n->precision == FV_STORE_F16) fv_conv2d_f16acc_ref(&p, x, ins[1], bias, y);
    else fv_conv2d_f32_ref(&p, x, ins[1], bias, y);
    break;
  }
  case FV_OP_BATCHNORM: {
    size_t plane = (size_t)(xd[2] * xd[3]);
    for (int64_t c = 0; c < xd[1]; c++) {
      float k = ins[1][c] / sqrtf(ins[4][c] + n->attrs.alpha);
      for (size_t i = 0; i < plane; i++) y[c * plane + i] = (x[c * plane + i] - ins[3][c]) * k + ins[2][c];
    }
    break;
  }
  case FV_OP_MAXPOOL:
  case FV_OP_AVGPOOL: {
    fv_pool2d_params p;
    fv_node_pool_params(n, xd, yd, &p);
    fv_pool2d_f32_ref(&p, x, y);
    break;
  }
  case FV_OP_RESIZE:
  case FV_OP_UPSAMPLE: {
    fv_resize_params p;
    fv_node_resize_params(n, xd, yd, &p);
    fv_resize_f32_ref(&p, x, y);
    break;
  }
  case FV_OP_SOFTMAX: {
    int64_t outer, len, inner;
    fv_node_softmax_bounds(g, n, &outer, &len, &inner);
    fv_softmax_f32_ref(x, outer, len, inner, y);
    break;
  }
  case FV_OP_KERNEL_APPLY: {
    fv_kernel_apply_params p;
    fv_node_kernel_apply_params(g, n, &p);
    const fv_rows_view all = {0, p.h};
    fv_kernel_apply_f32_rows_ref(&p, x, all, ins[1], all, y, all, 0, p.h);
    break;
  }
  case FV_OP_CONCAT: {
    int64_t off = 0;
    int axis = n->attrs.axis + (4 - g->tensors[n->outputs[0]].rank);
    for (int k = 0; k < n->num_inputs; k++) {
      int64_t d[4];
      dims_of(g, n->inputs[k], d);
      fv_concat_part_ref(ins[k], d, axis, off, y, yd, sizeof *y);
      off += d[axis];
    }
    break;
  }
  default:
    if (n->num_inputs == 2) {  /* Add, Sub, Mul, Div, Max, Min, Pow with a tensor exponent */
      int64_t bd[4];
      dims_of(g, n->inputs[1], bd);
      binary_f32(in, binary_op(n->op), x, xd, ins[1], bd, y, yd);
    } else {
      unary_f32(in, fv_node_activation(n), x, y, ny);
    }
    break;
  }
}

/* --- int8 kernels ----------------------------------------------------------------- */

/* A nearest resize by exactly 2 (as the generated code detects it) by the SIMD kernel; 0: not one. */
static int resize2x_s8(const fv_interp *in, const fv_node *n, const int64_t xd[4], const int64_t yd[4], const int8_t *x,
                       int8_t *y) {
  if ((n->op != FV_OP_RESIZE && n->op != FV_OP_UPSAMPLE) || xd[0] != 1 || simd_level(in) == 0) return 0;
  fv_resize_params p;
  fv_node_resize_params(n, xd, yd, &p);
  if (!fv_resize_is_2x(&p)) return 0;
#if defined(__x86_64__)
  const int rows = (int)(yd[1] * yd[2]);
  if (simd_level(in) == 2) fv_resize2x_s8_avx512(x, p.in_h, p.in_w, y, 0, rows);
  else fv_resize2x_s8_avx2(x, p.in_h, p.in_w, y, 0, rows);
  return 1;
#else
  (void)x, (void)y;
  return 0;
#endif
}

static void run_node_s8(fv_interp *in, const fv_node *n, const int8_t *const *ins, int8_t *y) {
  const fv_graph *g = in->g;
  const fv_s8_node *s = n->s8;
  const fv_tensor *xt = &g->tensors[n->inputs[0]], *yt = &g->tensors[n->outputs[0]];
  int64_t xd[4], yd[4];
  dims_of(g, n->inputs[0], xd);
  dims_of(g, n->outputs[0], yd);
  if (resize2x_s8(in, n, xd, yd, ins[0], y)) return;
  if (run_movement(g, n, (const void *const *)ins, y, 1, &s->pad_value)) return;
  switch (n->op) {
  case FV_OP_CONV: {
    fv_conv2d_s8_params p;
    fv_node_conv_s8_params(g, n, &p);
    const struct fv_interp_conv *c = conv_packed(in, n, &p, NULL, NULL, NULL);
    if (c && !fv_conv2d_s8_run(c->isa, &p, c->packed, ins[0], y, 0, p.geom.out_h, in->scratch)) break;
    fv_conv2d_s8_ref(&p, ins[0], s->weights, y);
    break;
  }
  case FV_OP_MAXPOOL:
  case FV_OP_AVGPOOL: {
    fv_pool2d_params p;
    fv_node_pool_params(n, xd, yd, &p);
    if (p.kind == FV_POOL_MAX && xd[0] == 1) maxpool_s8(in, &p, ins[0], y);
    else fv_pool2d_s8_ref(&p, xt->q.zero_point, s->rq_by_count, yt->q.zero_point, ins[0], y);
    break;
  }
  case FV_OP_CONCAT: {
    int64_t off = 0;
    int axis = n->attrs.axis + (4 - yt->rank);
    for (int k = 0; k < n->num_inputs; k++) {
      int64_t d[4];
      dims_of(g, n->inputs[k], d);
      const fv_tensor *it = &g->tensors[n->inputs[k]];
      const int8_t *src = ins[k];
      size_t nk = count(g, n->inputs[k]);
      if (!s->in_copy[k] && axis == 1 && d[0] == 1) {  /* the part is one contiguous run of the output */
        requantize_s8(in, src, nk, it->q.zero_point, s->in_rq[k], yt->q.zero_point, y + off * d[2] * d[3]);
        off += d[axis];
        continue;
      }
      int8_t *tmp = s->in_copy[k] ? NULL : temp_buffer(in, FV_NODE_MAX_INPUTS, nk);
      if (tmp) {
        requantize_s8(in, src, nk, it->q.zero_point, s->in_rq[k], yt->q.zero_point, tmp);
        src = tmp;
      }
      fv_concat_part_ref(src, d, axis, off, y, yd, 1);
      off += d[axis];
    }
    break;
  }
  case FV_OP_ADD:
  case FV_OP_SUB:
  case FV_OP_MUL:
  case FV_OP_DIV: {
    int64_t bd[4];
    dims_of(g, n->inputs[1], bd);
    if (n->op == FV_OP_ADD || n->op == FV_OP_SUB) add_s8(in, &s->add, ins[0], xd, ins[1], bd, y, yd);
    else fv_mul_s8_ref(&s->mul, ins[0], xd, ins[1], bd, y, yd);
    break;
  }
  case FV_OP_KERNEL_APPLY: {
    fv_kernel_apply_params p;
    fv_node_kernel_apply_params(g, n, &p);
    const fv_rows_view all = {0, p.h};
    if (simd_level(in) >= 1) fv_kernel_apply_s8_rows_avx2(&p, &s->mul, ins[0], all, ins[1], all, y, all, 0, p.h);
    else fv_kernel_apply_s8_rows_ref(&p, &s->mul, ins[0], all, ins[1], all, y, all, 0, p.h);
    break;
  }
  default: lut_s8(in, s->lut, ins[0], y, count(g, n->outputs[0])); break;
  }
}

/* A precision change: the source in its own storage, the result in the node's. */
static void run_convert(fv_interp *in, const fv_node *n, void *y) {
  const fv_graph *g = in->g;
  const fv_tensor *src = &g->tensors[n->inputs[0]], *dst = &g->tensors[n->outputs[0]];
  size_t num = count(g, n->outputs[0]);
  const void *x = src->data ? src->data : in->bufs[n->inputs[0]];
  if (dst->storage == FV_STORE_S8 && src->storage != FV_STORE_S8) {
    quantize_s8(in, x, num, dst->q.scale, dst->q.zero_point, y);
    return;
  }
  if (src->storage == FV_STORE_S8) dequantize_s8(in, x, num, src->q.scale, src->q.zero_point, y);
  else memcpy(y, x, num * sizeof(float));
  if (dst->storage == FV_STORE_F16) fv_round_f16_ref(y, num);
}

/* --- the schedule ------------------------------------------------------------------- */

/* An input as the node's precision needs it: the tensor, or it converted into temporary k. */
static const void *input_view(fv_interp *in, const fv_node *n, int k) {
  const fv_graph *g = in->g;
  int t = n->inputs[k];
  const fv_tensor *ts = &g->tensors[t];
  size_t num = count(g, t);
  /* constants the kernels do not read as values (shapes, pads, Conv weights of
   * an int8 node, which uses its lowered copy) pass as they are */
  if (ts->data && (ts->dtype != FV_DTYPE_FLOAT32 || (n->precision == FV_STORE_S8 && (k >= 2 || !n->s8->consts[k]))))
    return ts->data;
  if (n->op == FV_OP_CONVERT) return in->bufs[t] ? in->bufs[t] : ts->data;
  if (n->precision == FV_STORE_S8) {
    if (ts->data) return n->s8->consts[k];
    if (ts->storage == FV_STORE_S8) return in->bufs[t];
    int8_t *q = temp_buffer(in, k, num);
    if (q) quantize_s8(in, in->bufs[t], num, ts->q.scale, ts->q.zero_point, q);
    return q;
  }
  if (n->op == FV_OP_CONV && k == 1 && n->precision == FV_STORE_F16) return n->f16_weights;
  if (ts->storage == n->precision && !ts->data) return in->bufs[t];
  if (ts->data && n->precision == FV_STORE_F32) return ts->data;
  float *f = temp_buffer(in, k, num * sizeof *f);
  if (!f) return NULL;
  if (ts->data) memcpy(f, ts->data, num * sizeof *f);
  else if (ts->storage == FV_STORE_S8) dequantize_s8(in, in->bufs[t], num, ts->q.scale, ts->q.zero_point, f);
  else memcpy(f, in->bufs[t], num * sizeof *f);
  if (n->precision == FV_STORE_F16) fv_round_f16_ref(f, num);
  return f;
}

static int is_state_input(const fv_graph *g, int t) {
  for (int i = 0; i < g->num_states; i++)
    if (g->states[i].input == t) return 1;
  return 0;
}

size_t fv_interp_sanitize_inputs(fv_interp *in) {
  const fv_graph *g = in->g;
  size_t changed = 0;
  for (int i = 0; i < g->num_inputs; i++) {
    int t = g->inputs[i];
    if (is_state_input(g, t) || g->tensors[t].storage == FV_STORE_S8 || !in->bufs[t]) continue;
    changed += sanitize_f32(in, in->bufs[t], count(g, t));
  }
  return changed;
}

fv_status fv_interp_run(fv_interp *in, fv_error *err) {
  const fv_graph *g = in->g;
  float *scratch = NULL;
  in->inputs_sanitized += fv_interp_sanitize_inputs(in);
  for (int i = 0; i < g->num_nodes; i++) {
    const fv_node *n = &g->nodes[i];
    if (n->dead) continue;
    if (n->precision == FV_STORE_S8 && !n->s8 && n->op != FV_OP_CONVERT)
      return fv_fail(err, FV_ERR_ARG, "%s: node \"%s\" is int8 but not lowered", g->path, n->name);
    int t = n->outputs[0];
    size_t ny = count(g, t);
    if (!output_buffer(in, t)) return fv_fail(err, FV_ERR_NOMEM, "%s: node \"%s\": out of memory", g->path, n->name);
    const void *ins[FV_NODE_MAX_INPUTS] = {0};
    int ok = 1;
    for (int k = 0; k < n->num_inputs; k++)
      if (n->inputs[k] >= 0) ok &= (ins[k] = input_view(in, n, k)) != NULL;
    if (ok && n->op == FV_OP_CONVERT) run_convert(in, n, in->bufs[t]);
    else if (ok && n->precision == FV_STORE_S8) run_node_s8(in, n, (const int8_t *const *)ins, in->bufs[t]);
    else if (ok) run_node_f32(in, n, (const float *const *)ins, in->bufs[t]);
    if (ok && n->precision == FV_STORE_F16) in->f16_saturated += fv_round_f16_ref(in->bufs[t], ny);
    if (!ok) return fv_fail(err, FV_ERR_NOMEM, "%s: node \"%s\": out of memory", g->path, n->name);
    if (in->hook) {
      const float *view = fv_interp_buffer(in, t);
      if (!view && (scratch = realloc(scratch, ny * sizeof *scratch))) {
        fv_interp_read(in, t, scratch);
        view = scratch;
      }
      if (view) in->hook(in->hook_user, g, i, t, view);
    }
    for (int k = 0; k < n->num_inputs; k++) {
      int u = n->inputs[k];
      if (u >= 0 && in->last_use[u] == i && in->bufs[u]) release_buffer(in, u);
    }
  }
  free(scratch);
  return FV_OK;
}

void fv_interp_free(fv_interp *in) {
  if (in->bufs)
    for (int t = 0; t < in->num_bufs; t++)
      if (!in->slot_of || in->slot_of[t] < 0) free(in->bufs[t]);
  free(in->slot_of);
  if (in->slots)
    for (int s = 0; s < in->num_slots; s++) free(in->slots[s].data);
  free(in->slots);
  for (int k = 0; k <= FV_NODE_MAX_INPUTS; k++) free(in->temps[k]);
  free(in->bufs);
  free(in->last_use);
  if (in->convs)
    for (int i = 0; i < in->num_convs; i++) free(in->convs[i].packed);
  free(in->convs);
  free(in->scratch);
  memset(in, 0, sizeof *in);
}
