/* model.c, fused chains: a loop over the tile plan's bands, each running every
 * node of the chain on the rows that band needs (tiling.h). */
#include <stdio.h>
#include <string.h>

#include "emit.h"
#include "emit_internal.h"

/* How a node of a chain reaches tensor t in one band: a band buffer holding
 * rows [r[2k], ...) of it (BAND, BOTH) or the whole tensor (FULL_IN,
 * FULL_OUT, constants).  Element (c, y, x) is at ptr + c * plane + (y - row0) * width. */
typedef struct bview {
  char ptr[160], row0[32];
  long long rows, width, chans, plane;
  int step;  /* as an elementwise operand: 0 one value, 1 per channel, 2 one plane for every channel */
} bview;

static int band_buffered(const fv_tile_chain *ch, int t) {
  int k = fv_tile_find(ch, t);
  return k >= 0 && (ch->tensors[k].kind == FV_TILE_BAND || ch->tensors[k].kind == FV_TILE_BOTH);
}

static void band_view(const emitter *e, const fv_tile_chain *ch, const fv_node *n, int input, bview *v) {
  const fv_graph *g = e->g;
  const int t = input >= 0 ? n->inputs[input] : n->outputs[0];
  int64_t d[4];
  fv_emit_dims4(g, t, d);
  v->width = d[3], v->chans = d[1];
  const int k = fv_tile_find(ch, t);
  if (band_buffered(ch, t)) {
    char off[96];
    fv_emit_band_off_name(g, t, off, sizeof off);
    snprintf(v->ptr, sizeof v->ptr, "((%s *)(A + %s))", fv_emit_ctype(g->tensors[t].storage), off);
    snprintf(v->row0, sizeof v->row0, "r[%d]", 2 * k);
    v->rows = ch->tensors[k].rows;
  } else {
    if (input >= 0) fv_emit_operand_expr(e, n, input, v->ptr, sizeof v->ptr);
    else fv_emit_buf_expr(e, t, v->ptr, sizeof v->ptr);
    snprintf(v->row0, sizeof v->row0, "0");
    v->rows = d[2];
  }
  v->plane = v->rows * v->width;
  int64_t yd[4];
  fv_emit_dims4(g, n->outputs[0], yd);
  v->step = fv_emit_uk_plane_step(d, yd);
}

/* Element pointer of view v at channel `chan` (an expression), row `row`. */
static void band_ptr(const bview *v, const char *chan, const char *row, char *out, size_t size) {
  if (v->step == 0) snprintf(out, size, "%s", v->ptr);
  else snprintf(out, size, "(%s + (size_t)(%s) * %lld + (size_t)(%s - %s) * %lld)", v->ptr, v->step == 2 ? "0" : chan, v->plane,
                row, v->row0, v->width);
}

/* Whether node n runs inside a band (emit_band_node); chains with any other
 * node run layer by layer (fv_plan_config.can_band). */
int fv_emit_band_ok(const emitter *e, const fv_node *n) {
  const fv_graph *g = e->g;
  for (int i = 0; i < g->num_states; i++)  /* a state output: convolutions only (emit_held_rows) */
    if (g->states[i].output == n->outputs[0] && n->op != FV_OP_CONV) return 0;
  const int s8 = n->precision == FV_STORE_S8 && n->op != FV_OP_CONVERT;
  int64_t yd[4];
  fv_emit_dims4(g, n->outputs[0], yd);
  if (yd[0] != 1) return 0;
  switch (fv_op_traits_of(n->op)->halo) {  /* how its output rows map to input rows (ops.def) */
  case FV_HALO_WINDOW:  /* not lowered yet (fovea compile --plan): as if every int8 conv ran the board's kernel */
    if (s8) return !n->s8 || fv_emit_s8_conv_fast(e, n);
    return n->precision == FV_STORE_F16 || e->f32_isa != FV_ISA_REF;
  case FV_HALO_S2D: case FV_HALO_D2S: return 1;
  case FV_HALO_POOL:  /* int8: the 2x2/2 max ukernel only (fv_maxpool_s8 and fv_pool2d_s8_ref have no row form) */
    return s8 ? fv_emit_s8_pool_fast(g, n) : 1;
  case FV_HALO_RESIZE:  /* linear has no row form */
    return n->attrs.resize_mode == FV_RESIZE_NEAREST;
  case FV_HALO_CONCAT:
    return n->attrs.axis + (4 - g->tensors[n->outputs[0]].rank) == 1;
  case FV_HALO_APPLY: return 1;
  case FV_HALO_NONE: return 0;
  case FV_HALO_SAME: break;
  }
  for (int k = 0; k < n->num_inputs && k < 2; k++) {  /* elementwise: same dims, one value or one plane */
    if (n->inputs[k] < 0) continue;
    int64_t d[4];
    fv_emit_dims4(g, n->inputs[k], d);
    const int step = fv_emit_uk_plane_step(d, yd);
    if (step < 0 || (s8 && n->s8 && n->s8->consts[k] && step != 0)) return 0;
  }
  return n->num_inputs <= 2 || n->op == FV_OP_CLIP;
}

/* One elementwise call per channel of the band's rows [R0, R1) of y. */
static void emit_band_eltwise(emitter *e, int ni, const fv_tile_chain *ch) {
  const fv_graph *g = e->g;
  const fv_node *n = &g->nodes[ni];
  FILE *c = e->c;
  const int s8 = n->precision == FV_STORE_S8 && n->op != FV_OP_CONVERT;
  bview y, a, b = {.step = -1};
  band_view(e, ch, n, -1, &y);
  band_view(e, ch, n, 0, &a);
  const int binary = n->num_inputs > 1 && n->inputs[1] >= 0 && n->op != FV_OP_CLIP && !(n->op == FV_OP_POW && n->num_inputs < 2);
  if (binary) band_view(e, ch, n, 1, &b);
  const int k = fv_tile_find(ch, n->outputs[0]);
  char R0[16], R1[16], yp[400], ap[400], bp[400] = "", fb[40];
  snprintf(R0, sizeof R0, "r[%d]", 2 * k), snprintf(R1, sizeof R1, "r[%d]", 2 * k + 1);
  band_ptr(&y, "ch", R0, yp, sizeof yp);
  band_ptr(&a, "ch", R0, ap, sizeof ap);
  if (binary) band_ptr(&b, "ch", R0, bp, sizeof bp);
  if (s8) {  /* int8 constant operands (one value, fv_emit_band_ok): their requantized copies */
    for (int i = 0; i < 2; i++)
      if (n->s8 && n->s8->consts[i]) snprintf(i ? bp : ap, sizeof ap, "n%d_const%d", ni, i);
  }
  fprintf(c, "      const size_t count = (size_t)(%s - %s) * %lld;\n      for (int ch = 0; ch < %lld; ch++) {\n", R1, R0, y.width, y.chans);
  const fv_tensor *xt = &g->tensors[n->inputs[0]], *yt = &g->tensors[n->outputs[0]];
  const int sa = a.step ? 1 : 0, sb = b.step ? 1 : 0;
  if (n->op == FV_OP_SANITIZE) {
    fprintf(c, "        fv_sanitize_f32_%s(%s, count, %s);\n", fv_emit_uk_ref_isa(e), ap, yp);
    e->used |= K_UK_SANITIZE;
  } else if (n->op == FV_OP_CONVERT || n->op == FV_OP_IDENTITY) {
    if (n->op == FV_OP_IDENTITY) fprintf(c, "        memcpy(%s, %s, count * %d);\n", yp, ap, fv_emit_elem_bytes(yt->storage));
    else if (xt->storage == FV_STORE_F16 || yt->storage == FV_STORE_F16)
      fv_emit_convert_f16(e, n, "        ", ap, yp, "count");
    else if (yt->storage == FV_STORE_S8) {
      fprintf(c, "        const uk_call u = {.kind = UK_QUANT, .x = %s, .y = %s, .scale = %s, .zp0 = %d};\n        run_uk(ctx, &u, count, UK_GRAIN);\n",
              ap, yp, fv_emit_float_lit(yt->q.scale, fb), yt->q.zero_point);
      e->used |= K_UK_QUANT;
    } else if (xt->storage == FV_STORE_S8) {
      fprintf(c, "        const uk_call u = {.kind = UK_DEQUANT, .x = %s, .y = %s, .scale = %s, .zp0 = %d};\n        run_uk(ctx, &u, count, UK_GRAIN);\n",
              ap, yp, fv_emit_float_lit(xt->q.scale, fb), xt->q.zero_point);
      e->used |= K_UK_QUANT;
    } else fprintf(c, "        memcpy(%s, %s, count * 4);\n", yp, ap);
  } else if (binary) {
    if (s8 && (n->op == FV_OP_ADD || n->op == FV_OP_SUB)) {
      fprintf(c, "        const uk_call u = {.kind = UK_ADD, .p = &p, .x = %s, .sa = %d, .b = %s, .sb = %d, .y = %s};\n"
                 "        run_uk(ctx, &u, count, UK_GRAIN);\n", ap, sa, bp, sb, yp);
      e->used |= K_UK_ADD;
    } else if (!s8 && n->precision == FV_STORE_F32 && n->op != FV_OP_POW) {
      fprintf(c, "        const uk_call u = {.kind = UK_BINARY, .op = %s, .x = %s, .sa = %d, .b = %s, .sb = %d, .y = %s};\n"
                 "        run_uk(ctx, &u, count, UK_GRAIN);\n", fv_emit_binary_name(n->op), ap, sa, bp, sb, yp);
      e->used |= K_UK_BINARY;
    } else {  /* the reference kernels, on one channel's rows */
      fprintf(c, "        const int64_t rows = %s - %s, ad[4] = {1, 1, %s, %lld}, bd[4] = {1, 1, %s, %lld}, yd[4] = {1, 1, rows, %lld};\n",
              R1, R0, sa ? "rows" : "1", sa ? a.width : 1LL, sb ? "rows" : "1", sb ? b.width : 1LL, y.width);
      if (s8) fprintf(c, "        fv_mul_s8_ref(&p, %s, ad, %s, bd, %s, yd);\n", ap, bp, yp), e->used |= K_ELTWISE_S8;
      else fprintf(c, "        fv_binary_%s_ref(%s, %s, ad, %s, bd, %s, yd);\n", n->precision == FV_STORE_F16 ? "f16" : "f32",
                   fv_emit_binary_name(n->op), ap, bp, yp), e->used |= K_BINARY_F32;
    }
  } else if (s8) {
    fprintf(c, "        const uk_call u = {.kind = UK_LUT, .p = n%d_lut, .x = %s, .y = %s};\n        run_uk(ctx, &u, count, UK_GRAIN);\n", ni, ap, yp);
    e->used |= K_UK_REQUANT;
  } else if (n->precision == FV_STORE_F16) {
    fprintf(c, "        fv_unary_f16_ref(act, %s, %s, count);\n", ap, yp);
    e->used |= K_UNARY_F32;
  } else {
    fprintf(c, "        const uk_call u = {.kind = UK_UNARY, .act = act, .x = %s, .y = %s};\n        run_uk(ctx, &u, count, UK_GRAIN);\n", ap, yp);
    e->used |= K_UK_BINARY;
  }
  fputs("      }\n", c);
}

/* The hold scheme (planner.h): a state output written into the slot its
 * input shares, while later bands still read rows of that input.  Band b
 * writes its share's rows [s0, held) into the slot and holds [held, s1) back
 * in the HOLD buffer, which band b + 1 commits once it has read the input. */
static int hold_buf(const emitter *e, int t) {
  const int b = e->plan->tensor_buf[t];
  return b >= 0 ? e->plan->bufs[b].hold : -1;
}

static int held_from(const fv_tile_chain *ch, int kin, int kout, int b) {
  const int N = ch->num_bands, T = ch->num_tensors;
  int p0, p1;
  fv_tile_share(ch->tensors[kout].height, N, b, &p0, &p1);
  int first_later = p1;
  for (int j = b + 1; j < N; j++) {
    const size_t i = (size_t)j * T + kin;
    if (ch->row0[i] < ch->row1[i] && ch->row0[i] < first_later) first_later = ch->row0[i];
  }
  return first_later > p0 ? first_later : p0;
}

static int state_input_of(const fv_graph *g, int out) {
  for (int i = 0; i < g->num_states; i++)
    if (g->states[i].output == out) return g->states[i].input;
  return -1;
}

/* Copies `rows` rows (C expressions, like the first rows) of each of `chans`
 * channel planes: dst + ch*dst_plane + dst_row*width <- src + ch*src_plane +
 * src_row*width, elements of `eb` bytes. */
static void emit_rows_copy(FILE *c, const char *indent, long long chans, long long width, int eb, const char *dst,
                           long long dst_plane, const char *dst_row, const char *src, long long src_plane,
                           const char *src_row, const char *rows) {
  fprintf(c, "%sfor (int ch = 0; ch < %lld; ch++)\n"
             "%s  memcpy(%s + (size_t)ch * %lld + (size_t)(%s) * %lld, %s + (size_t)ch * %lld + (size_t)(%s) * %lld,\n"
             "%s         (size_t)(%s) * %lld * %d);\n",
          indent, chans, indent, dst, dst_plane, dst_row, width, src, src_plane, src_row, width, indent, rows, width, eb);
}

/* The hold buffer of state output t, as a pointer expression. */
static void hold_ptr(emitter *e, int t, char *out, size_t size) {
  char hoff[96];
  fv_emit_band_off_name(e->g, t, hoff, sizeof hoff);
  snprintf(out, size, "(%s *)(A + OFFH%s)", fv_emit_ctype(e->g->tensors[t].storage), hoff + 4);
}

/* Commits the rows band `b` (an expression) held back: "held_T<t>[b]" up to its share's end. */
static void emit_commit_held(emitter *e, const fv_tile_chain *ch, int t, const char *b) {
  const fv_graph *g = e->g;
  const fv_mem_buf *hb = &e->plan->bufs[hold_buf(e, t)];
  int64_t d[4];
  fv_emit_dims4(g, t, d);
  char slot[160], hold[160];
  fv_emit_buf_expr(e, t, slot, sizeof slot);
  hold_ptr(e, t, hold, sizeof hold);
  const int H = (int)d[2], N = ch->num_bands;
  fprintf(e->c, "      {\n        const int h0 = held_T%d[%s], h1 = (int)((int64_t)(%s + 1) * %d / %d);\n", t, b, b, H, N);
  emit_rows_copy(e->c, "        ", d[1], d[3], fv_emit_elem_bytes(g->tensors[t].storage), slot, H * d[3], "h0", hold,
                 (long long)hb->rows * d[3], "0", "h1 - h0");
  fputs("      }\n", e->c);
}

/* A node in a band: its output's index k in the chain's tensors, and the
 * views of its output y and first input x. */
typedef struct band_layer {
  const fv_node *n;
  int ni, s8, k;
  bview x, y;
} band_layer;

/* The rows views of x and y and the band's output rows, as a kernel's row-form arguments. */
static void rows_args(const band_layer *l, char *out, size_t size) {
  snprintf(out, size, "%s, (fv_rows_view){%s, %lld}, %s, (fv_rows_view){%s, %lld}, r[%d], r[%d]", l->x.ptr, l->x.row0,
           l->x.rows, l->y.ptr, l->y.row0, l->y.rows, 2 * l->k, 2 * l->k + 1);
}

static void band_conv(emitter *e, const band_layer *l, const fv_tile_chain *ch) {
  const fv_node *n = l->n;
  FILE *c = e->c;
  const int ni = l->ni, k = l->k;
  const bview *x = &l->x, *y = &l->y;
  const char *dt = l->s8 ? "s8" : n->precision == FV_STORE_F16 ? "f16" : "f32";
  fv_conv_isa isa = l->s8 ? e->s8_isa : n->precision == FV_STORE_F16 ? e->f16_isa : e->f32_isa;
  fv_emit_conv_params(e, n, ni, "      ");
  e->used |= l->s8 ? K_CONV_S8_FAST : n->precision == FV_STORE_F16 ? K_CONV_F16_FAST : K_CONV_F32_FAST;
  if (hold_buf(e, n->outputs[0]) >= 0 && ch->tensors[k].kind == FV_TILE_FULL_OUT) {  /* into the slot, the rest held */
    const int t = n->outputs[0];
    char hold[160];
    hold_ptr(e, t, hold, sizeof hold);
    fputs("      if (band > 0)  /* the previous band's held rows: this band has read the state input */\n", c);
    emit_commit_held(e, ch, t, "band - 1");
    fprintf(c, "      run_conv_%s(ctx, %s, &p, n%d_packed, %s, (fv_rows_view){%s, %lld}, %s, FV_WHOLE(%lld), r[%d], held_T%d[band]);\n"
               "      run_conv_%s(ctx, %s, &p, n%d_packed, %s, (fv_rows_view){%s, %lld}, %s,\n"
               "                  (fv_rows_view){held_T%d[band], %d}, held_T%d[band], r[%d]);\n",
            dt, fv_emit_isa_enum(isa), ni, x->ptr, x->row0, x->rows, y->ptr, y->rows, 2 * k, t, dt, fv_emit_isa_enum(isa), ni, x->ptr,
            x->row0, x->rows, hold, t, e->plan->bufs[hold_buf(e, t)].rows, t, 2 * k + 1);
    return;
  }
  char args[800];
  rows_args(l, args, sizeof args);
  fprintf(c, "      run_conv_%s(ctx, %s, &p, n%d_packed, %s);\n", dt, fv_emit_isa_enum(isa), ni, args);
}

/* SpaceToDepth, DepthToSpace, pooling and nearest Resize: the whole-tensor
 * kernels' row forms (layer by layer: emit_node). */
static void band_rows_kernel(emitter *e, const band_layer *l) {
  const fv_node *n = l->n;
  FILE *c = e->c;
  int64_t xd[4], yd[4];
  fv_emit_dims4(e->g, n->inputs[0], xd);
  fv_emit_dims4(e->g, n->outputs[0], yd);
  char args[800];
  rows_args(l, args, sizeof args);
  const bview *x = &l->x, *y = &l->y;
  const int k = l->k;
  if (n->op == FV_OP_SPACE_TO_DEPTH || n->op == FV_OP_DEPTH_TO_SPACE) {
    fprintf(c, "      fv_%s_rows_ref(%s, %d, %d, %d, %d, %d, %s);\n", n->op == FV_OP_SPACE_TO_DEPTH ? "space_to_depth" : "depth_to_space",
            n->attrs.order == FV_SHUFFLE_CRD ? "FV_SHUFFLE_CRD" : "FV_SHUFFLE_DCR", n->attrs.block, (int)xd[1], (int)xd[2],
            (int)xd[3], fv_emit_elem_bytes(n->precision), args);
    e->used |= K_SHUFFLE;
  } else if ((n->op == FV_OP_MAXPOOL || n->op == FV_OP_AVGPOOL) && l->s8) {
    fprintf(c, "      fv_maxpool2x2_s8_rows_%s(%s, (fv_rows_view){%s, %lld}, %d, %s, (fv_rows_view){%s, %lld}, %d, %d, r[%d], r[%d]);\n",
            e->uk_isa, x->ptr, x->row0, x->rows, (int)xd[3], y->ptr, y->row0, y->rows, (int)yd[3], (int)yd[1], 2 * k, 2 * k + 1);
    e->used |= K_UK_POOL_ROWS;
  } else if (n->op == FV_OP_MAXPOOL || n->op == FV_OP_AVGPOOL) {
    fv_emit_pool_params(c, "      ", n, xd, yd);
    fprintf(c, "      fv_pool2d_%s_rows_ref(&p, %s);\n", n->precision == FV_STORE_F16 ? "f16" : "f32", args);
    e->used |= K_POOL_F32;
  } else {
    fv_resize_params rp;
    fv_node_resize_params(n, xd, yd, &rp);
    if (fv_emit_elem_bytes(n->precision) == 1 && fv_resize_is_2x(&rp)) {
      fprintf(c, "      fv_resize2x_s8_rows_%s(%s, (fv_rows_view){%s, %lld}, %d, %s, (fv_rows_view){%s, %lld}, %d, r[%d], r[%d]);\n",
              e->uk_isa, x->ptr, x->row0, x->rows, (int)xd[3], y->ptr, y->row0, y->rows, (int)yd[1], 2 * k, 2 * k + 1);
      e->used |= K_UK_RESIZE_ROWS;
      return;
    }
    fv_emit_resize_params(c, "      ", &rp);
    fprintf(c, "      fv_resize_nearest_rows_ref(&p, %d, %s);\n", fv_emit_elem_bytes(n->precision), args);
    e->used |= K_RESIZE;
  }
}

/* A channel Concat: each input's channels copied (int8: requantized) into y's rows. */
static void band_concat(emitter *e, const band_layer *l, const fv_tile_chain *ch) {
  const fv_node *n = l->n;
  FILE *c = e->c;
  const int k = l->k;
  char R0[16], yp[400], xp[400], chan[48];
  snprintf(R0, sizeof R0, "r[%d]", 2 * k);
  fprintf(c, "      const size_t count = (size_t)(r[%d] - r[%d]) * %lld;\n", 2 * k + 1, 2 * k, l->y.width);
  long long off = 0;
  for (int i = 0; i < n->num_inputs; i++) {
    bview xi;
    band_view(e, ch, n, i, &xi);
    xi.step = 1;
    snprintf(chan, sizeof chan, "ch + %lld", off);
    band_ptr(&l->y, chan, R0, yp, sizeof yp);
    band_ptr(&xi, "ch", R0, xp, sizeof xp);
    fprintf(c, "      for (int ch = 0; ch < %lld; ch++) {\n", xi.chans);
    if (l->s8 && !n->s8->in_copy[i]) {
      fprintf(c, "        const uk_call u = {.kind = UK_LUT, .p = n%d_cat%d, .x = %s, .y = %s};\n"
                 "        run_uk(ctx, &u, count, UK_GRAIN);\n", l->ni, i, xp, yp);
      e->used |= K_UK_REQUANT;
    } else fprintf(c, "        memcpy(%s, %s, count * %d);\n", yp, xp, fv_emit_elem_bytes(n->precision));
    fputs("      }\n", c);
    off += xi.chans;
  }
}

/* A FV_TILE_BOTH output: the band's share of rows also into the whole tensor
 * (a state output: [s0, held) into the slot, [held, s1) into the hold buffer). */
static void band_write_whole(emitter *e, const band_layer *l, const fv_tile_chain *ch) {
  const int t = l->n->outputs[0];
  const fv_tile_tensor *tt = &ch->tensors[l->k];
  const bview *y = &l->y;
  FILE *c = e->c;
  char whole[160];
  fv_emit_buf_expr(e, t, whole, sizeof whole);
  const int eb = fv_emit_elem_bytes(e->g->tensors[t].storage);
  char from_s0[64], from_s1[64];
  snprintf(from_s0, sizeof from_s0, "s0 - %s", y->row0);
  snprintf(from_s1, sizeof from_s1, "s1 - %s", y->row0);
  if (hold_buf(e, t) < 0) {
    fprintf(c, "      const int s0 = (int)((int64_t)band * %d / %d), s1 = (int)((int64_t)(band + 1) * %d / %d);\n",
            tt->height, ch->num_bands, tt->height, ch->num_bands);
    emit_rows_copy(c, "      ", y->chans, y->width, eb, whole, (long long)tt->height * y->width, "s0", y->ptr, y->plane, from_s0,
                   "s1 - s0");
    return;
  }
  char hold[160];
  hold_ptr(e, t, hold, sizeof hold);
  fputs("      if (band > 0)  /* the previous band's held rows: this band has read the state input */\n", c);
  emit_commit_held(e, ch, t, "band - 1");
  fprintf(c, "      const int s0 = (int)((int64_t)band * %d / %d), s1 = held_T%d[band], h1 = (int)((int64_t)(band + 1) * %d / %d);\n",
          tt->height, ch->num_bands, t, tt->height, ch->num_bands);
  emit_rows_copy(c, "      ", y->chans, y->width, eb, whole, (long long)tt->height * y->width, "s0", y->ptr, y->plane, from_s0,
                 "s1 - s0");
  emit_rows_copy(c, "      ", y->chans, y->width, eb, hold, (long long)e->plan->bufs[hold_buf(e, t)].rows * y->width, "0", y->ptr,
                 y->plane, from_s1, "h1 - s1");
}

/* Node ni of chain ch, for the rows of its output that band `band` computes. */
static fv_status emit_band_node(emitter *e, int ni, const fv_tile_chain *ch, fv_error *err) {
  const fv_graph *g = e->g;
  const fv_node *n = &g->nodes[ni];
  FILE *c = e->c;
  if (!fv_emit_band_ok(e, n)) return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: node \"%s\": not runnable in a band", g->path, n->name);
  band_layer l = {.n = n, .ni = ni, .s8 = n->precision == FV_STORE_S8 && n->op != FV_OP_CONVERT, .k = fv_tile_find(ch, n->outputs[0])};
  band_view(e, ch, n, -1, &l.y);
  band_view(e, ch, n, 0, &l.x);
  fv_emit_layer_comment(e, n, "    ");
  fputs("    {\n      FV_LAYER_BEGIN();\n", c);
  switch (n->op) {
  case FV_OP_CONV: band_conv(e, &l, ch); break;
  case FV_OP_SPACE_TO_DEPTH: case FV_OP_DEPTH_TO_SPACE: case FV_OP_MAXPOOL: case FV_OP_AVGPOOL: case FV_OP_RESIZE:
  case FV_OP_UPSAMPLE:
    band_rows_kernel(e, &l);
    break;
  case FV_OP_CONCAT: band_concat(e, &l, ch); break;
  case FV_OP_KERNEL_APPLY: {  /* x's rows with their halo, the weights' rows as the output's */
    bview w;
    band_view(e, ch, n, 1, &w);
    char views[800];
    snprintf(views, sizeof views, "%s, (fv_rows_view){%s, %lld}, %s, (fv_rows_view){%s, %lld}, %s, (fv_rows_view){%s, %lld}, r[%d], r[%d]",
             l.x.ptr, l.x.row0, l.x.rows, w.ptr, w.row0, w.rows, l.y.ptr, l.y.row0, l.y.rows, 2 * l.k, 2 * l.k + 1);
    fv_emit_kernel_apply(e, n, "      ", views);
    break;
  }
  default:
    if (l.s8 && (n->op == FV_OP_ADD || n->op == FV_OP_SUB || n->op == FV_OP_MUL || n->op == FV_OP_DIV))
      fv_emit_s8_binary_params(e, n, "      ");
    else if (!l.s8 && n->op != FV_OP_CONVERT && n->op != FV_OP_IDENTITY && n->op != FV_OP_SANITIZE &&
             !(n->num_inputs > 1 && n->inputs[1] >= 0 && n->op != FV_OP_CLIP))
      fv_emit_act_decl(e, n, "      ");
    emit_band_eltwise(e, ni, ch);
  }
  if (n->precision == FV_STORE_F16) e->used |= K_FP16;
  if (ch->tensors[l.k].kind == FV_TILE_BOTH) band_write_whole(e, &l, ch);
  fprintf(c, "      FV_LAYER_END(%d);\n    }\n    FV_AFTER_LAYER(%d);\n", e->plan->node_step[ni], e->plan->node_step[ni]);
  return FV_OK;
}

/* --skip-unblurred: operand `input` of the gated Mul, and its pointer at
 * channel `ch`, at the first row of the Mul's output that the band computes. */
static void skip_operand(emitter *e, const fv_tile_chain *ch, const fv_skip *s, int input, bview *v, char *ptr, size_t size) {
  const fv_node *m = &e->g->nodes[s->mul];
  char row0[32];
  snprintf(row0, sizeof row0, "r[%d]", 2 * fv_tile_find(ch, m->outputs[0]));
  band_view(e, ch, m, input, v);
  band_ptr(v, "ch", row0, ptr, size);
}

/* --skip-unblurred (emit_skip.c): skip_band = whether the gate is zero over
 * the rows of the gated Mul's output that this band computes. */
static void emit_skip_test(emitter *e, const fv_tile_chain *ch, const fv_skip *s) {
  const fv_node *m = &e->g->nodes[s->mul];
  const int km = fv_tile_find(ch, m->outputs[0]);
  bview gv;
  char ptr[320];
  skip_operand(e, ch, s, s->gate_input, &gv, ptr, sizeof ptr);
  FILE *c = e->c;
  fprintf(c, "      /* the gate %s over this band's rows: all zero, the layers it multiplies are skipped */\n",
          e->g->tensors[m->inputs[s->gate_input]].name);
  fprintf(c, "      skip_band = 1;\n      for (int ch = 0; ch < %lld && skip_band; ch++) {\n", gv.step == 2 ? 1LL : gv.chans);
  fprintf(c, "        const float *gate = %s;\n", ptr);
  fprintf(c, "        for (size_t i = 0; i < (size_t)(r[%d] - r[%d]) * %lld; i++)\n", 2 * km + 1, 2 * km, gv.width);
  fputs("          if (gate[i] != 0.0f) {\n            skip_band = 0;\n            break;\n          }\n      }\n", c);
}

/* In a skipped band the Mul's y operand holds no value of this band: zero
 * its rows, so that the Mul computes 0 * 0 (emit_skip.c says why that gives the same bits). */
static void emit_skip_zero_y(emitter *e, const fv_tile_chain *ch, const fv_skip *s) {
  const int km = fv_tile_find(ch, e->g->nodes[s->mul].outputs[0]);
  bview yv;
  char ptr[320];
  skip_operand(e, ch, s, s->y_input, &yv, ptr, sizeof ptr);
  fprintf(e->c, "    if (skip_band)\n      for (int ch = 0; ch < %lld; ch++)\n", yv.chans);
  fprintf(e->c, "        memset(%s, 0, (size_t)(r[%d] - r[%d]) * %lld * sizeof(float));\n", ptr, 2 * km + 1, 2 * km, yv.width);
}

/* Chain ch: a loop over its bands, each running every node of the chain on
 * the rows that band needs, from a table of them (tiling.h). */
fv_status fv_emit_chain(emitter *e, int ci, char *emitted, fv_error *err) {
  const fv_tile_chain *ch = &e->o->tiles->chains[ci];
  FILE *c = e->c;
  fprintf(c, "\n  /* chain %d: steps %d..%d, %d layers fused over %d bands of %d rows (halo %d rows);\n"
             "   * band buffers %lld bytes, working set %lld bytes, %.1f%% MACs recomputed */\n  {\n",
          ci, ch->first_step, ch->last_step, ch->num_nodes, ch->num_bands, ch->band_rows, ch->halo, (long long)ch->band_bytes,
          (long long)ch->working_set, ch->macs ? 100.0 * (double)ch->extra_macs / (double)ch->macs : 0.0);
  fprintf(c, "    /* per band, rows [row0, row1) of each tensor:");
  for (int k = 0; k < ch->num_tensors; k++) fprintf(c, "%s %s", k ? "," : "", e->g->tensors[ch->tensors[k].tensor].name);
  fprintf(c, " */\n    static const int32_t rows[%d][%d] = {\n", ch->num_bands, 2 * ch->num_tensors);
  for (int b = 0; b < ch->num_bands; b++) {
    fputs("      {", c);
    for (int k = 0; k < ch->num_tensors; k++) {
      size_t i = (size_t)b * ch->num_tensors + k;
      fprintf(c, "%s%d, %d", k ? ", " : "", ch->row0[i], ch->row1[i]);
    }
    fputs("},\n", c);
  }
  fputs("    };\n", c);
  for (int k = 0; k < ch->num_tensors; k++) {  /* state outputs through hold buffers: the first row each band holds back */
    const int t = ch->tensors[k].tensor, kin = fv_tile_find(ch, state_input_of(e->g, t));
    if (hold_buf(e, t) < 0 || kin < 0) continue;
    fprintf(c, "    static const int32_t held_T%d[%d] = {", t, ch->num_bands);
    for (int b = 0; b < ch->num_bands; b++) fprintf(c, "%s%d", b ? ", " : "", held_from(ch, kin, k, b));
    fputs("};\n", c);
  }
  fv_skip s = {0};
  const int skip = e->o->skip_unblurred && fv_skip_find(e->g, ch, &s);
  fprintf(c, "    for (int band = 0; band < %d; band++) {\n      const int32_t *r = rows[band];\n", ch->num_bands);
  if (skip) fputs("      int skip_band = 0;  /* 1: the gate is zero over this band's rows (--skip-unblurred) */\n", c);
  if (skip && s.check_after < 0) emit_skip_test(e, ch, &s);
  fv_status st = FV_OK;
  for (int i = 0; !st && i < ch->num_nodes; i++) {
    const int wrap = skip && !s.keep[i] && i > s.check_after;
    if (wrap) fputs("    if (!skip_band) {\n", c);
    if (skip && ch->nodes[i] == s.mul) emit_skip_zero_y(e, ch, &s);
    fv_emit_constants(e, ch->nodes[i], emitted);
    st = emit_band_node(e, ch->nodes[i], ch, err);
    if (wrap) fputs("    }\n", c);
    if (skip && i == s.check_after) emit_skip_test(e, ch, &s);
  }
  fv_skip_free(&s);
  fputs("    }\n", c);
  for (int k = 0; k < ch->num_tensors; k++) {  /* what the last band held */
    const int t = ch->tensors[k].tensor;
    if (hold_buf(e, t) < 0 || fv_tile_find(ch, state_input_of(e->g, t)) < 0) continue;
    char last[16];
    snprintf(last, sizeof last, "%d", ch->num_bands - 1);
    emit_commit_held(e, ch, t, last);
  }
  fprintf(c, "  }\n  FV_AFTER_CHAIN(%d);\n", ci);
  return st;
}
