/* model.c, layer by layer: one call to a runtime kernel per node, over named
 * offsets into the caller's arena and state. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "emit_internal.h"

static void emit_dims(emitter *e, const char *name, const int64_t d[4]) {
  fprintf(e->c, "  static const int64_t %s[4] = {%lld, %lld, %lld, %lld};\n", name, (long long)d[0], (long long)d[1],
          (long long)d[2], (long long)d[3]);
}

static void emit_binary_dims(emitter *e, const int64_t a[4], const int64_t b[4], const int64_t y[4]) {
  emit_dims(e, "ad", a);
  emit_dims(e, "bd", b);
  emit_dims(e, "yd", y);
}

/* A built fv_conv2d_params record (node_params.h) as a C initializer. */
static void print_conv_geom(FILE *f, const fv_conv2d_params *p) {
  fprintf(f, "{%d, %d, %d, %d, %d, %d, %d, %d, %d, %d, %d, %d, %d, %d, {%d, ", p->in_c, p->in_h, p->in_w, p->out_c, p->out_h,
          p->out_w, p->k_h, p->k_w, p->stride_h, p->stride_w, p->pad_top, p->pad_left, p->dil_h, p->dil_w, (int)p->act.op);
  fv_emit_print_float(f, p->act.alpha);
  fputs(", ", f);
  fv_emit_print_float(f, p->act.beta);
  fputs("}}", f);
}

/* Broadcast steps for the elementwise kernels: 1 for a tensor of the output's
 * dims, 0 for a single value; -1 for any other broadcast (the reference kernel). */
static int uk_step(const int64_t d[4], const int64_t y[4]) {
  if (d[0] == y[0] && d[1] == y[1] && d[2] == y[2] && d[3] == y[3]) return 1;
  return d[0] * d[1] * d[2] * d[3] == 1 ? 0 : -1;
}

/* 2: one H x W plane repeated over the output's channels (batch 1). */
int fv_emit_uk_plane_step(const int64_t d[4], const int64_t y[4]) {
  int st = uk_step(d, y);
  if (st < 0 && y[0] == 1 && d[0] == 1 && d[1] == 1 && d[2] == y[2] && d[3] == y[3]) st = 2;
  return st;
}

/* The constant parameter records of a pooling and a Resize layer, as `p`
 * (built by node_params.h). */
void fv_emit_pool_params(FILE *c, const char *indent, const fv_node *n, const int64_t xd[4], const int64_t yd[4]) {
  fv_pool2d_params p;
  fv_node_pool_params(n, xd, yd, &p);
  fprintf(c, "%sstatic const fv_pool2d_params p = {%s, %d, %d, %d, %d, %d, %d, %d, %d, %d, %d, %d, %d};\n", indent,
          p.kind == FV_POOL_MAX ? "FV_POOL_MAX" : "FV_POOL_AVG", p.c, p.in_h, p.in_w, p.out_h, p.out_w, p.k_h, p.k_w,
          p.stride_h, p.stride_w, p.pad_top, p.pad_left, p.count_include_pad);
}

void fv_emit_resize_params(FILE *c, const char *indent, const fv_resize_params *p) {
  fprintf(c, "%sstatic const fv_resize_params p = {%d, %d, %d, %d, %d, %d, %d, %d, ", indent, (int)p->mode, (int)p->coord,
          (int)p->nearest, p->c, p->in_h, p->in_w, p->out_h, p->out_w);
  fv_emit_print_float(c, p->scale_h);
  fputs(", ", c);
  fv_emit_print_float(c, p->scale_w);
  fputs("};\n", c);
}

/* Whether int8 pooling node n runs the 2x2/2 max pooling ukernel. */
int fv_emit_s8_pool_fast(const fv_graph *g, const fv_node *n) {
  int64_t xd[4], yd[4];
  fv_emit_dims4(g, n->inputs[0], xd);
  fv_emit_dims4(g, n->outputs[0], yd);
  return n->op == FV_OP_MAXPOOL && n->attrs.kernel[0] == 2 && n->attrs.kernel[1] == 2 && n->attrs.stride[0] == 2 &&
         n->attrs.stride[1] == 2 && n->attrs.pads[0] == 0 && n->attrs.pads[1] == 0 && yd[2] == xd[2] / 2 &&
         yd[3] == xd[3] / 2 && xd[0] == 1;
}

/* Whether int8 pooling node n runs the general max pooling ukernel (any other
 * window, stride and padding; batch 1, as the reference's plane loop). */
int fv_emit_s8_maxpool_any(const fv_graph *g, const fv_node *n) {
  int64_t xd[4];
  fv_emit_dims4(g, n->inputs[0], xd);
  return n->op == FV_OP_MAXPOOL && xd[0] == 1 && !fv_emit_s8_pool_fast(g, n);
}

/* The fv_binary_op op computes with (ops.def's binary column), as C source. */
const char *fv_emit_binary_name(fv_op op) {
  static const char *const names[] = {
      [FV_BINARY_ADD] = "FV_BINARY_ADD", [FV_BINARY_SUB] = "FV_BINARY_SUB", [FV_BINARY_MUL] = "FV_BINARY_MUL",
      [FV_BINARY_DIV] = "FV_BINARY_DIV", [FV_BINARY_MAX] = "FV_BINARY_MAX", [FV_BINARY_MIN] = "FV_BINARY_MIN",
      [FV_BINARY_POW] = "FV_BINARY_POW"};
  return names[fv_op_traits_of(op)->binary];
}

/* A Convert to or from binary16 storage (the other side f32 or s8), with the
 * interpreter's arithmetic: round once saturating; widen exactly. */
void fv_emit_convert_f16(emitter *e, const fv_node *n, const char *indent, const char *x, const char *y,
                             const char *count) {
  const fv_tensor *xt = &e->g->tensors[n->inputs[0]], *yt = &e->g->tensors[n->outputs[0]];
  char fb[40];
  if (xt->storage == FV_STORE_S8)
    fprintf(e->c, "%sfv_dequantize_s8_f16_ref(%s, %s, %s, %d, %s);\n", indent, x, count, fv_emit_float_lit(xt->q.scale, fb), xt->q.zero_point, y);
  else if (yt->storage == FV_STORE_S8)
    fprintf(e->c, "%sfv_quantize_f16_s8_ref(%s, %s, %s, %d, %s);\n", indent, x, count, fv_emit_float_lit(yt->q.scale, fb), yt->q.zero_point, y);
  else if (xt->storage == FV_STORE_F32) fprintf(e->c, "%sfv_f32_to_f16_ref(%s, %s, %s);\n", indent, x, count, y);
  else if (yt->storage == FV_STORE_F32) fprintf(e->c, "%sfv_f16_to_f32_ref(%s, %s, %s);\n", indent, x, count, y);
  else fprintf(e->c, "%smemcpy(%s, %s, (size_t)(%s) * 2);\n", indent, y, x, count);
  e->used |= K_FP16;
}

/* The comment above a layer's call: name, operator, shapes, precision, MACs. */
void fv_emit_layer_comment(const emitter *e, const fv_node *n, const char *indent) {
  const fv_graph *g = e->g;
  const fv_tensor *yt = &g->tensors[n->outputs[0]];
  char shape[64];
  fv_emit_shape_text(g, n->outputs[0], shape, sizeof shape);
  const char *prec = n->precision == FV_STORE_S8 ? "int8" : n->precision == FV_STORE_F16 ? "fp16" : "fp32";
  fprintf(e->c, "\n%s/* %s  %s%s%s", indent, n->name, fv_op_name(n->op), n->act_name ? "+" : "", n->act_name ? fv_op_name(n->act_op) : "");
  if (n->op == FV_OP_CONV)
    fprintf(e->c, " %dx%d%s  %lld->%lld", n->attrs.kernel[0], n->attrs.kernel[1], n->attrs.stride[0] > 1 ? "/2" : "",
            (long long)g->tensors[n->inputs[0]].dims[1], (long long)yt->dims[1]);
  fprintf(e->c, "  %s  %s", shape, prec);
  if (n->macs) fprintf(e->c, "  %.1f MMAC", (double)n->macs * 1e-6);
  if (n->precision == FV_STORE_S8 && n->op != FV_OP_CONVERT)
    fprintf(e->c, "  (out scale %.6g, zero point %d)", yt->q.scale, yt->q.zero_point);
  fputs(" */\n", e->c);
}

/* `static const fv_activation act` of a unary layer. */
void fv_emit_act_decl(emitter *e, const fv_node *n, const char *indent) {
  const fv_activation a = fv_node_activation(n);
  fprintf(e->c, "%sstatic const fv_activation act = {%d, ", indent, (int)a.op);
  fv_emit_print_float(e->c, a.alpha);
  fputs(", ", e->c);
  fv_emit_print_float(e->c, a.beta);
  fputs("};\n", e->c);
}

/* `static const ... p`: an int8 Add/Sub or Mul/Div's parameters. */
void fv_emit_s8_binary_params(emitter *e, const fv_node *n, const char *indent) {
  if (n->op == FV_OP_ADD || n->op == FV_OP_SUB) {
    const fv_add_s8_params *p = &n->s8->add;
    fprintf(e->c, "%sstatic const fv_add_s8_params p = {%d, %d, %d, %d, %d, %d, %d, %d};\n", indent, p->a_zp, p->b_zp,
            p->out_zp, p->ka, p->kb, p->n, p->out_min, p->out_max);
  } else {
    const fv_mul_s8_params *p = &n->s8->mul;
    fprintf(e->c, "%sstatic const fv_mul_s8_params p = {%d, %d, %d, {%d, %d}, %d, %d};\n", indent, p->a_zp, p->b_zp,
            p->out_zp, p->rq.m, p->rq.n, p->out_min, p->out_max);
  }
}

/* KernelApply n (kernel_apply.h): its parameters, then the row-form call on
 * `views` ("x, xv, w, wv, y, yv, oy0, oy1"), which the layer call and the band
 * call share.  int8 runs the twin of the board's elementwise kernels: AVX2
 * (boards with avx2 or avx512 ones), NEON, else the reference. */
void fv_emit_kernel_apply(emitter *e, const fv_node *n, const char *indent, const char *views) {
  fv_kernel_apply_params p;
  fv_node_kernel_apply_params(e->g, n, &p);
  fprintf(e->c, "%sstatic const fv_kernel_apply_params ka = {%d, %d, %d, %d};\n", indent, p.c, p.k, p.h, p.w);
  if (n->precision == FV_STORE_S8) {
    fv_emit_s8_binary_params(e, n, indent);
    const int x86 = !strcmp(e->uk_isa, "avx2") || !strcmp(e->uk_isa, "avx512"), neon = !strcmp(e->uk_isa, "neon");
    fprintf(e->c, "%sfv_kernel_apply_s8_rows_%s(&ka, &p, %s);\n", indent, x86 ? "avx2" : neon ? "neon" : "ref", views);
  } else fprintf(e->c, "%sfv_kernel_apply_%s_rows_ref(&ka, %s);\n", indent, n->precision == FV_STORE_F16 ? "f16" : "f32", views);
  e->used |= K_KERNEL_APPLY;
}

/* A node's operands as emit_node's family emitters read them: x, b the first
 * two inputs ("" when b is absent), y the output, their dims, and the output's
 * element count and element bytes. */
typedef struct layer {
  const fv_node *n;
  int ni, s8;
  char x[160], y[160], b[160];
  int64_t xd[4], yd[4], bd[4], count, elem;
} layer;

/* `static const ... p`: a Conv's parameters (int8: with its zero points,
 * output bounds and requantization arrays n<index>_bias, _rq, _rq_neg). */
void fv_emit_conv_params(emitter *e, const fv_node *n, int ni, const char *indent) {
  const fv_graph *g = e->g;
  FILE *c = e->c;
  if (n->precision == FV_STORE_S8) {
    fv_conv2d_s8_params p;
    fv_node_conv_s8_params(g, n, &p);
    fprintf(c, "%sstatic const fv_conv2d_s8_params p = {", indent);
    print_conv_geom(c, &p.geom);
    fprintf(c, ", %d, %d, %d, %d, n%d_bias, n%d_rq, n%d_rq%s};\n", p.in_zp, p.out_zp, p.out_min, p.out_max, ni, ni, ni,
            p.rq_neg != p.rq_pos ? "_neg" : "");
  } else {
    fv_conv2d_params p;
    fv_node_conv_params(g, n, &p);
    fprintf(c, "%sstatic const fv_conv2d_params p = ", indent);
    print_conv_geom(c, &p);
    fputs(";\n", c);
  }
}

/* A Conv: the board's kernel (fp16: always, its weights and bias in the blob,
 * emit_f16_conv_blob), else the reference kernel. */
static void conv_layer(emitter *e, const layer *l) {
  const fv_node *n = l->n;
  FILE *c = e->c;
  const int ni = l->ni, f16 = n->precision == FV_STORE_F16;
  fv_emit_conv_params(e, n, ni, "    ");
  if (l->s8 ? fv_emit_s8_conv_fast(e, n) : f16 || e->f32_isa != FV_ISA_REF) {
    const fv_conv_isa isa = l->s8 ? e->s8_isa : f16 ? e->f16_isa : e->f32_isa;
    fprintf(c, "    run_conv_%s(ctx, %s, &p, n%d_packed, %s, FV_WHOLE(%d), %s, FV_WHOLE(%d), 0, %d);\n",
            l->s8 ? "s8" : f16 ? "f16" : "f32", fv_emit_isa_enum(isa), ni, l->x, (int)l->xd[2], l->y, (int)l->yd[2], (int)l->yd[2]);
    e->used |= l->s8 ? K_CONV_S8_FAST : f16 ? K_CONV_F16_FAST : K_CONV_F32_FAST;
  } else if (l->s8) {
    fprintf(c, "    fv_conv2d_s8_ref(&p, %s, n%d_w, %s);\n", l->x, ni, l->y);
    e->used |= K_CONV_S8;
  } else {
    char bias[160] = "NULL";
    if (n->num_inputs > 2 && n->inputs[2] >= 0) fv_emit_buf_expr(e, n->inputs[2], bias, sizeof bias);
    fprintf(c, "    fv_conv2d_f32_ref(&p, %s, %s, %s, %s);\n", l->x, l->b, bias, l->y);
    e->used |= K_CONV_F32;
  }
}

static void pool_layer(emitter *e, const layer *l) {
  const fv_node *n = l->n;
  FILE *c = e->c;
  fv_emit_pool_params(c, "    ", n, l->xd, l->yd);
  if (l->s8 && fv_emit_s8_pool_fast(e->g, n)) {
    fprintf(c, "    const uk_call u = {.kind = UK_POOL, .x = %s, .y = %s, .in_h = %d, .in_w = %d, .out_h = %d, .out_w = %d};\n"
               "    run_uk(ctx, &u, %d, 1);\n", l->x, l->y, (int)l->xd[2], (int)l->xd[3], (int)l->yd[2], (int)l->yd[3],
            (int)(l->yd[1] * l->yd[2]));
    e->used |= K_UK_POOL;
  } else if (l->s8 && fv_emit_s8_maxpool_any(e->g, n)) {  /* rows split over the pool, two at a time */
    fprintf(c, "    const uk_call u = {.kind = UK_MAXPOOL, .p = &p, .x = %s, .y = %s};\n    run_uk(ctx, &u, %d, 2);\n", l->x, l->y,
            (int)(l->yd[1] * l->yd[2]));
    e->used |= K_UK_MAXPOOL;
  } else if (l->s8) {
    char rq[32] = "NULL";
    if (n->s8->rq_by_count) snprintf(rq, sizeof rq, "n%d_rq_count", l->ni);
    fprintf(c, "    fv_pool2d_s8_ref(&p, %d, %s, %d, %s, %s);\n", e->g->tensors[n->inputs[0]].q.zero_point, rq,
            e->g->tensors[n->outputs[0]].q.zero_point, l->x, l->y);
    e->used |= K_POOL_S8;
  } else {
    fprintf(c, "    fv_pool2d_%s_ref(&p, %s, %s);\n", n->precision == FV_STORE_F16 ? "f16" : "f32", l->x, l->y);
    e->used |= K_POOL_F32;
  }
}

static void resize_layer(emitter *e, const layer *l) {
  const fv_node *n = l->n;
  FILE *c = e->c;
  const int64_t *xd = l->xd, *yd = l->yd;
  fv_resize_params rp;
  fv_node_resize_params(n, xd, yd, &rp);
  if (l->elem == 1 && xd[0] == 1 && fv_resize_is_2x(&rp)) {
    fprintf(c, "    const uk_call u = {.kind = UK_RESIZE, .x = %s, .y = %s, .in_h = %d, .in_w = %d};\n    run_uk(ctx, &u, %d, 2);\n",
            l->x, l->y, (int)xd[2], (int)xd[3], (int)(yd[1] * yd[2]));
    e->used |= K_UK_RESIZE;
    return;
  }
  fv_emit_resize_params(c, "    ", &rp);
  if (n->attrs.resize_mode == FV_RESIZE_NEAREST)
    fprintf(c, "    fv_resize_nearest_ref(&p, %lld, %s, %s);\n", (long long)l->elem, l->x, l->y);
  else fprintf(c, "    fv_resize_%s_ref(&p, %s, %s);\n", n->precision == FV_STORE_F16 ? "f16" : "f32", l->x, l->y);
  e->used |= K_RESIZE;
}

/* Float only: an int8 model keeps Softmax in float between conversions (its
 * s8 rule is NONE), as the interpreter does. */
static fv_status softmax_layer(emitter *e, const layer *l, fv_error *err) {
  if (l->s8) return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: node \"%s\": an int8 Softmax (it runs in float)", e->g->path, l->n->name);
  int64_t outer, len, inner;
  fv_node_softmax_bounds(e->g, l->n, &outer, &len, &inner);
  fprintf(e->c, "    fv_softmax_%s_ref(%s, %lld, %lld, %lld, %s);\n", l->n->precision == FV_STORE_F16 ? "f16" : "f32", l->x,
          (long long)outer, (long long)len, (long long)inner, l->y);
  e->used |= K_SOFTMAX;
  return FV_OK;
}

static fv_status concat_layer(emitter *e, const layer *l, fv_error *err) {
  const fv_graph *g = e->g;
  const fv_node *n = l->n;
  FILE *c = e->c;
  int axis = n->attrs.axis + (4 - g->tensors[n->outputs[0]].rank);
  emit_dims(e, "yd", l->yd);
  int64_t off = 0;
  for (int k = 0; k < n->num_inputs; k++) {
    char xk[160], dn[16];
    int64_t d[4];
    fv_emit_operand_expr(e, n, k, xk, sizeof xk);
    fv_emit_dims4(g, n->inputs[k], d);
    int64_t inner = 1;
    for (int i = axis + 1; i < 4; i++) inner *= d[i];
    if (l->s8 && !n->s8->in_copy[k]) {
      if (l->yd[0] != 1 || axis != 1)
        return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: node \"%s\": int8 Concat with rescaling only along channels",
                       g->path, n->name);
      fprintf(c, "    {\n      const uk_call u = {.kind = UK_LUT, .p = n%d_cat%d, .x = %s, .y = %s + %lld};\n"
                 "      run_uk(ctx, &u, %lld, UK_GRAIN);\n    }\n", l->ni, k, xk, l->y, (long long)(off * inner),
              (long long)fv_tensor_count(&g->tensors[n->inputs[k]]));
      e->used |= K_UK_REQUANT;
    } else {
      snprintf(dn, sizeof dn, "d%d", k);
      emit_dims(e, dn, d);
      fprintf(c, "    fv_concat_part_ref(%s, %s, %d, %lld, %s, yd, %lld);\n", xk, dn, axis, (long long)off, l->y, (long long)l->elem);
      e->used |= K_COPY;
    }
    off += d[axis];
  }
  return FV_OK;
}

/* SpaceToDepth, DepthToSpace, Slice, Pad and Identity: data movement. */
static void copy_layer(emitter *e, const layer *l) {
  const fv_node *n = l->n;
  FILE *c = e->c;
  switch (n->op) {
  case FV_OP_SPACE_TO_DEPTH:
  case FV_OP_DEPTH_TO_SPACE:
    fprintf(c, "    fv_%s_%s(%s, %d, %d, %d, %d, %lld, %s, %s);\n",
            n->op == FV_OP_SPACE_TO_DEPTH ? "space_to_depth" : "depth_to_space", n->op == FV_OP_SPACE_TO_DEPTH ? fv_emit_uk_ref_isa(e) : "ref",
            n->attrs.order == FV_SHUFFLE_CRD ? "FV_SHUFFLE_CRD" : "FV_SHUFFLE_DCR", n->attrs.block, (int)l->xd[1], (int)l->xd[2],
            (int)l->xd[3], (long long)l->elem, l->x, l->y);
    e->used |= K_UK_SHUFFLE;
    break;
  case FV_OP_SLICE:
    emit_dims(e, "xd", l->xd);
    emit_dims(e, "yd", l->yd);
    emit_dims(e, "start", n->attrs.slice_start);
    emit_dims(e, "step", n->attrs.slice_step);
    fprintf(c, "    fv_slice_ref(%s, xd, start, step, %s, yd, %lld);\n", l->x, l->y, (long long)l->elem);
    e->used |= K_COPY;
    break;
  case FV_OP_PAD:
    emit_dims(e, "xd", l->xd);
    emit_dims(e, "yd", l->yd);
    emit_dims(e, "before", n->attrs.pad_before);
    if (l->s8) fprintf(c, "    static const int8_t value = %d;\n", n->s8->pad_value);
    else if (n->precision == FV_STORE_F16) fprintf(c, "    static const uint16_t value = 0x%04x;\n", fv_f16_narrow(n->attrs.pad_value));
    else {
      fputs("    static const float value = ", c);
      fv_emit_print_float(c, n->attrs.pad_value);
      fputs(";\n", c);
    }
    fprintf(c, "    fv_pad_ref(%s, xd, before, &value, %s, yd, %lld);\n", l->x, l->y, (long long)l->elem);
    e->used |= K_COPY;
    break;
  default:  /* Identity */
    fprintf(c, "    memcpy(%s, %s, %lld);\n", l->y, l->x, (long long)(l->count * l->elem));
  }
}

static void convert_layer(emitter *e, const layer *l) {
  const fv_node *n = l->n;
  FILE *c = e->c;
  const fv_tensor *xt = &e->g->tensors[n->inputs[0]], *yt = &e->g->tensors[n->outputs[0]];
  const long long count = (long long)l->count;
  char fb[40];
  if (xt->storage == FV_STORE_F16 || yt->storage == FV_STORE_F16) {
    char cnt[32];
    snprintf(cnt, sizeof cnt, "%lld", count);
    fv_emit_convert_f16(e, n, "    ", l->x, l->y, cnt);
  } else if (yt->storage == FV_STORE_S8 && isfinite(yt->q.scale) && yt->q.scale > 0.0f) {
    fprintf(c, "    const uk_call u = {.kind = UK_QUANT, .x = %s, .y = %s, .scale = %s, .zp0 = %d};\n"
               "    run_uk(ctx, &u, %lld, UK_GRAIN);\n", l->x, l->y, fv_emit_float_lit(yt->q.scale, fb), yt->q.zero_point, count);
    e->used |= K_UK_QUANT;
  } else if (yt->storage == FV_STORE_S8) {
    fprintf(c, "    fv_quantize_s8_ref(%s, %lld, %s, %d, %s);\n", l->x, count, fv_emit_float_lit(yt->q.scale, fb), yt->q.zero_point, l->y);
    e->used |= K_QUANTIZE;
  } else if (xt->storage == FV_STORE_S8) {
    fprintf(c, "    const uk_call u = {.kind = UK_DEQUANT, .x = %s, .y = %s, .scale = %s, .zp0 = %d};\n"
               "    run_uk(ctx, &u, %lld, UK_GRAIN);\n", l->x, l->y, fv_emit_float_lit(xt->q.scale, fb), xt->q.zero_point, count);
    e->used |= K_UK_QUANT;
  } else fprintf(c, "    memcpy(%s, %s, %lld);\n", l->y, l->x, count * 4);
}

/* An int8 Add/Sub (the ukernel when each operand is whole or one value) or Mul/Div. */
static void binary_s8_layer(emitter *e, const layer *l) {
  const fv_node *n = l->n;
  FILE *c = e->c;
  char a8[160], b8[160];
  for (int k = 0; k < 2; k++) {
    char *dst = k ? b8 : a8;
    if (n->s8->consts[k]) snprintf(dst, sizeof a8, "n%d_const%d", l->ni, k);
    else fv_emit_buf_expr(e, n->inputs[k], dst, sizeof a8);
  }
  fv_emit_s8_binary_params(e, n, "    ");
  const int add = n->op == FV_OP_ADD || n->op == FV_OP_SUB;
  const int sa = uk_step(l->xd, l->yd), sb = uk_step(l->bd, l->yd);
  if (add && sa >= 0 && sb >= 0) {
    fprintf(c, "    const uk_call u = {.kind = UK_ADD, .p = &p, .x = %s, .sa = %d, .b = %s, .sb = %d, .y = %s};\n"
               "    run_uk(ctx, &u, %lld, UK_GRAIN);\n", a8, sa, b8, sb, l->y, (long long)l->count);
    e->used |= K_UK_ADD;
    return;
  }
  emit_binary_dims(e, l->xd, l->bd, l->yd);
  fprintf(c, "    fv_%s_s8_ref(&p, %s, ad, %s, bd, %s, yd);\n", add ? "add" : "mul", a8, b8, l->y);
  e->used |= K_ELTWISE_S8;
}

/* A float binary operator: the ukernel for whole operands, one value or one
 * plane per channel; the reference kernel (ad, bd, yd dims) otherwise and for Pow. */
static void binary_layer(emitter *e, const layer *l) {
  const fv_node *n = l->n;
  FILE *c = e->c;
  const int sa = fv_emit_uk_plane_step(l->xd, l->yd), sb = fv_emit_uk_plane_step(l->bd, l->yd);
  const int uk = n->precision != FV_STORE_F16 && sa >= 0 && sb >= 0 && n->op != FV_OP_POW;
  if (uk && (sa == 2 || sb == 2)) {  /* per channel, one plane broadcast */
    const long long plane = (long long)(l->yd[2] * l->yd[3]);
    fprintf(c, "    const size_t plane = %lld;\n    for (int ch = 0; ch < %d; ch++) {\n"
               "      const uk_call u = {.kind = UK_BINARY, .op = %s, .x = %s%s, .sa = %d, .b = %s%s, .sb = %d, .y = %s + ch * plane};\n"
               "      run_uk(ctx, &u, plane, UK_GRAIN);\n    }\n",
            plane, (int)l->yd[1], fv_emit_binary_name(n->op), l->x, sa == 1 ? " + ch * plane" : "", sa ? 1 : 0, l->b,
            sb == 1 ? " + ch * plane" : "", sb ? 1 : 0, l->y);
    e->used |= K_UK_BINARY;
  } else if (uk) {
    fprintf(c, "    const uk_call u = {.kind = UK_BINARY, .op = %s, .x = %s, .sa = %d, .b = %s, .sb = %d, .y = %s};\n"
               "    run_uk(ctx, &u, %lld, UK_GRAIN);\n", fv_emit_binary_name(n->op), l->x, sa, l->b, sb, l->y, (long long)l->count);
    e->used |= K_UK_BINARY;
  } else {
    emit_binary_dims(e, l->xd, l->bd, l->yd);
    fprintf(c, "    fv_binary_%s_ref(%s, %s, ad, %s, bd, %s, yd);\n", n->precision == FV_STORE_F16 ? "f16" : "f32",
            fv_emit_binary_name(n->op), l->x, l->b, l->y);
    e->used |= K_BINARY_F32;
  }
}

/* A unary operator: int8 through its lookup table, float through the activation. */
static void unary_layer(emitter *e, const layer *l) {
  FILE *c = e->c;
  const long long count = (long long)l->count;
  if (l->s8) {
    fprintf(c, "    const uk_call u = {.kind = UK_LUT, .p = n%d_lut, .x = %s, .y = %s};\n    run_uk(ctx, &u, %lld, UK_GRAIN);\n", l->ni,
            l->x, l->y, count);
    e->used |= K_UK_REQUANT;
    return;
  }
  fv_emit_act_decl(e, l->n, "    ");
  if (l->n->precision == FV_STORE_F16) {
    fprintf(c, "    fv_unary_f16_ref(act, %s, %s, %lld);\n", l->x, l->y, count);
    e->used |= K_UNARY_F32;
  } else {
    fprintf(c, "    const uk_call u = {.kind = UK_UNARY, .act = act, .x = %s, .y = %s};\n    run_uk(ctx, &u, %lld, UK_GRAIN);\n", l->x,
            l->y, count);
    e->used |= K_UK_BINARY;
  }
}

static void layer_operands(const emitter *e, int ni, layer *l) {
  const fv_graph *g = e->g;
  const fv_node *n = &g->nodes[ni];
  *l = (layer){.n = n, .ni = ni, .s8 = n->precision == FV_STORE_S8 && n->op != FV_OP_CONVERT, .bd = {1, 1, 1, 1}};
  fv_emit_operand_expr(e, n, 0, l->x, sizeof l->x);
  fv_emit_buf_expr(e, n->outputs[0], l->y, sizeof l->y);
  if (n->num_inputs > 1 && n->inputs[1] >= 0) fv_emit_operand_expr(e, n, 1, l->b, sizeof l->b);
  fv_emit_dims4(g, n->inputs[0], l->xd);
  fv_emit_dims4(g, n->outputs[0], l->yd);
  if (l->b[0]) fv_emit_dims4(g, n->inputs[1], l->bd);
  l->count = fv_tensor_count(&g->tensors[n->outputs[0]]);
  l->elem = fv_emit_elem_bytes(n->precision);
}

fv_status fv_emit_node(emitter *e, int ni, fv_error *err) {
  const fv_graph *g = e->g;
  const fv_node *n = &g->nodes[ni];
  layer l;
  layer_operands(e, ni, &l);
  fv_emit_layer_comment(e, n, "  ");
  fputs("  {\n", e->c);
  fputs("    FV_LAYER_BEGIN();\n", e->c);
  fv_status st = FV_OK;
  switch (n->op) {
  case FV_OP_CONV: conv_layer(e, &l); break;
  case FV_OP_MAXPOOL: case FV_OP_AVGPOOL: pool_layer(e, &l); break;
  case FV_OP_RESIZE: case FV_OP_UPSAMPLE: resize_layer(e, &l); break;
  case FV_OP_CONCAT: st = concat_layer(e, &l, err); break;
  case FV_OP_SOFTMAX: st = softmax_layer(e, &l, err); break;
  case FV_OP_SPACE_TO_DEPTH: case FV_OP_DEPTH_TO_SPACE: case FV_OP_SLICE: case FV_OP_PAD: case FV_OP_IDENTITY:
    copy_layer(e, &l);
    break;
  case FV_OP_SANITIZE:
    fprintf(e->c, "    fv_sanitize_f32_%s(%s, %lld, %s);\n", fv_emit_uk_ref_isa(e), l.x, (long long)l.count, l.y);
    e->used |= K_UK_SANITIZE;
    break;
  case FV_OP_CONVERT: convert_layer(e, &l); break;
  case FV_OP_KERNEL_APPLY: {
    char views[600];
    snprintf(views, sizeof views, "%s, FV_WHOLE(%d), %s, FV_WHOLE(%d), %s, FV_WHOLE(%d), 0, %d", l.x, (int)l.xd[2], l.b,
             (int)l.xd[2], l.y, (int)l.yd[2], (int)l.yd[2]);
    fv_emit_kernel_apply(e, n, "    ", views);
    break;
  }
  case FV_OP_ADD: case FV_OP_SUB: case FV_OP_MUL: case FV_OP_DIV: case FV_OP_MAX: case FV_OP_MIN:
    l.s8 ? binary_s8_layer(e, &l) : binary_layer(e, &l);
    break;
  default:
    if (n->op == FV_OP_POW && n->num_inputs == 2) l.s8 ? binary_s8_layer(e, &l) : binary_layer(e, &l);
    else if (n->op == FV_OP_BATCHNORM)
      st = fv_fail(err, FV_ERR_UNSUPPORTED, "%s: node \"%s\": a BatchNormalization not folded into a Conv", g->path, n->name);
    else unary_layer(e, &l);
  }
  if (st) return st;
  if (n->precision == FV_STORE_F16) e->used |= K_FP16;  /* every fp16 kernel rounds through fp16.h */
  fprintf(e->c, "    FV_LAYER_END(%d);\n  }\n  FV_AFTER_LAYER(%d);\n", e->plan->node_step[ni], e->plan->node_step[ni]);
  return FV_OK;
}
