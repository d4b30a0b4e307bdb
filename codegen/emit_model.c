/* model.c around its layers: the prelude (offsets, macros, the thread pool,
 * the kernel runners), reset, init, the arena poison, model_run's graph input
 * and output copies and the fv_model record; and model.h.  The fixed text is
 * codegen/templates/model.c.in and model.h.in. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "emit.h"
#include "emit_internal.h"

static fv_status put(const emitter *e, const char *section, const fv_template_var *vars, fv_error *err) {
  return fv_emit_template(e->c, "model.c.in", section, vars, err);
}

static int64_t aligned(int64_t n) { return (n + FV_PLAN_ALIGN - 1) / FV_PLAN_ALIGN * FV_PLAN_ALIGN; }

/* The header comment, the includes, the caller's frame and the scratch offset. */
static fv_status emit_head(const emitter *e, fv_error *err) {
  const fv_emit_opts *o = e->o;
  const fv_mem_plan *plan = e->plan;
  char arena[24], lower[24], ratio[32], state[24], layers[16];
  snprintf(arena, sizeof arena, "%lld", (long long)plan->arena_size);
  snprintf(lower, sizeof lower, "%lld", (long long)plan->lower_bound);
  snprintf(ratio, sizeof ratio, "%.3f", plan->lower_bound ? (double)plan->arena_size / (double)plan->lower_bound : 1.0);
  snprintf(state, sizeof state, "%lld", (long long)plan->state_size);
  snprintf(layers, sizeof layers, "%d", plan->num_steps);
  const fv_template_var head[] = {{"MODEL_NAME", o->model_name}, {"SOURCE", o->source}, {"PRECISION", o->precision},
                                  {"BOARD", o->board ? o->board->name : "host"}, {"BOARD_DESC", o->board ? o->board->desc : ""},
                                  {"ARENA_BYTES", arena}, {"LOWER_BOUND", lower}, {"ARENA_RATIO", ratio},
                                  {"STATE_BYTES", state}, {"LAYERS", layers}, {NULL, NULL}};
  fv_status st = put(e, "header", head, err);
  fprintf(e->c, "#include <math.h>\n#include <stdint.h>\n#include <string.h>\n\n#include \"fovea/fp16.h\"\n#include \"fovea/kernels.h\"\n"
          "%s%s%s%s#include \"model.h\"\n#include \"weights.h\"\n\n",
          e->used & (K_CONV_S8_FAST | K_CONV_F32_FAST | K_CONV_F16_FAST) ? "#include \"conv2d_s8.h\"\n" : "",
          e->used & K_KERNEL_APPLY ? "#include \"kernel_apply.h\"\n" : "", e->used & K_SOFTMAX ? "#include \"softmax_f32.h\"\n" : "",
          e->used & K_UK_ANY ? "#include \"ukernels.h\"\n" : "");
  if (!st && o->frame) {
    char fw[16], fh[16], gw[16], gh[16];
    snprintf(fw, sizeof fw, "%d", o->frame->frame_w), snprintf(fh, sizeof fh, "%d", o->frame->frame_h);
    snprintf(gw, sizeof gw, "%d", o->frame->w), snprintf(gh, sizeof gh, "%d", o->frame->h);
    const fv_template_var frame[] = {{"FRAME_W", fw}, {"FRAME_H", fh}, {"GRAPH_W", gw}, {"GRAPH_H", gh}, {NULL, NULL}};
    st = put(e, "frame_window", frame, err);
  }
  char offset[24];
  snprintf(offset, sizeof offset, "%lld", (long long)aligned(plan->arena_size));
  const fv_template_var scratch[] = {{"ISA", fv_conv_isa_name(e->s8_isa)}, {"OFFSET", offset}, {NULL, NULL}};
  return st ? st : put(e, "scratch", scratch, err);
}

/* One offset macro per planned tensor, band buffer and hold buffer. */
static void emit_offsets(const emitter *e) {
  const fv_graph *g = e->g;
  const fv_mem_plan *plan = e->plan;
  FILE *c = e->c;
  fputs("/* Arena and state offsets: one per tensor, from the memory plan. */\n", c);
  for (int t = 0; t < g->num_tensors; t++) {
    int b = plan->tensor_buf[t];
    if (b < 0) continue;
    char off[96], shape[64];
    fv_emit_off_name(g, t, off, sizeof off);
    fv_emit_shape_text(g, t, shape, sizeof shape);
    const fv_mem_buf *bf = &plan->bufs[b];
    fprintf(c, "#define %-40s %8lld  /* %s %s %s, %lld bytes, steps %d..%d */\n", off, (long long)bf->offset,
            bf->region == FV_REGION_STATE ? "state" : "arena", shape,
            g->tensors[t].storage == FV_STORE_S8 ? "int8" : g->tensors[t].storage == FV_STORE_F16 ? "binary16" : "float",
            (long long)bf->bytes, bf->first, bf->last);
  }
  for (int b = 0; b < plan->num_bufs; b++) {
    const fv_mem_buf *bf = &plan->bufs[b];
    if (bf->kind == FV_BUF_TENSOR) continue;
    char off[96];
    fv_emit_band_off_name(g, bf->tensor, off, sizeof off);
    if (bf->kind == FV_BUF_HOLD) off[3] = 'H';  /* OFFH_: the rows of a state output held back */
    fprintf(c, "#define %-40s %8lld  /* %s buffer of chain %d, %d rows, %lld bytes, steps %d..%d */\n", off,
            (long long)bf->offset, bf->kind == FV_BUF_HOLD ? "hold" : "band", bf->chain, bf->rows, (long long)bf->bytes, bf->first,
            bf->last);
  }
}

/* The layer table, for profiles: name, operator, MACs per step, and two more
 * entries, the model's edges, so that a profile accounts for the whole frame. */
static fv_status emit_layer_table(const emitter *e, fv_error *err) {
  char layers[16];
  snprintf(layers, sizeof layers, "%d", e->plan->num_steps + 2);
  const fv_template_var vars[] = {{"LAYERS", layers}, {NULL, NULL}};
  fv_status st = put(e, "layer_table", vars, err);
  for (int s = 0; !st && s < e->plan->num_steps; s++) {
    const fv_node *nd = &e->g->nodes[e->plan->steps[s]];
    fprintf(e->c, "  {\"%s\", \"%s\", %lldLL},\n", nd->name, fv_op_name(nd->op), (long long)nd->macs);
  }
  return st ? st : put(e, "layer_table_end", NULL, err);
}

/* run_conv_<dt>: a convolution's output rows split over the pool. */
static fv_status emit_conv_runner(const emitter *e, const char *dt, const char *elem_type, const char *params, fv_error *err) {
  const fv_template_var vars[] = {{"DT", dt}, {"TYPE", elem_type}, {"PARAMS", params}, {NULL, NULL}};
  return put(e, "conv_runner", vars, err);
}

/* run_uk and the uk_range cases of the ukernels the model calls. */
static fv_status emit_ukernels(const emitter *e, fv_error *err) {
  static const struct { unsigned family; const char *section; } cases[] = {
      {K_UK_REQUANT, "uk_requant"}, {K_UK_ADD, "uk_add"},       {K_UK_QUANT, "uk_quant"},
      {K_UK_POOL, "uk_pool"},       {K_UK_MAXPOOL, "uk_maxpool"}, {K_UK_RESIZE, "uk_resize"},
      {K_UK_BINARY, "uk_binary"},
  };
  const fv_template_var vars[] = {{"ISA", e->uk_isa}, {"REF_ISA", fv_emit_uk_ref_isa(e)}, {NULL, NULL}};
  fv_status st = put(e, "uk_head", NULL, err);
  if (!st && (e->used & K_UK_MAXPOOL)) st = put(e, "uk_maxpool_kind", NULL, err);
  if (!st) st = put(e, "uk_head_rest", NULL, err);
  for (size_t i = 0; !st && i < sizeof cases / sizeof cases[0]; i++)
    if (e->used & cases[i].family) st = put(e, cases[i].section, vars, err);
  return st ? st : put(e, "uk_tail", NULL, err);
}

/* model_reset: the recurrent state to zero (int8: to its zero point). */
static void emit_reset(const emitter *e) {
  const fv_graph *g = e->g;
  FILE *c = e->c;
  fputs("static void model_reset(void *context) {\n  unsigned char *S = ((model_context *)context)->state;\n", c);
  for (int i = 0; i < g->num_states; i++) {
    int t = g->states[i].input;
    if (e->plan->tensor_buf[t] < 0) continue;
    char off[96];
    fv_emit_off_name(g, t, off, sizeof off);
    const fv_tensor *ts = &g->tensors[t];
    if (ts->storage == FV_STORE_S8)
      fprintf(c, "  memset(S + %s, %d, %lld);  /* zero is the zero point */\n", off, ts->q.zero_point, (long long)fv_tensor_count(ts));
    else fprintf(c, "  memset(S + %s, 0, %lld);\n", off, (long long)fv_tensor_count(ts) * fv_emit_elem_bytes(ts->storage));
  }
  fputs("  (void)S;\n}\n\n", c);
}

/* Whether arena buffer b dies at step s (s < 0: after chain -1 - s), for fv_arena_poison. */
static int dies_at(const emitter *e, int b, int s) {
  const fv_mem_plan *plan = e->plan;
  const fv_tile_plan *tiles = e->o->tiles;
  const fv_tile_chain *chain = s < 0 ? &tiles->chains[-1 - s] : NULL;
  const int in_chain = s >= 0 && tiles && tiles->node_chain[plan->steps[s]] >= 0;
  const fv_mem_buf *bf = &plan->bufs[b];
  if (bf->region != FV_REGION_ARENA || bf->state_copy || fv_graph_is_output(e->g, bf->tensor)) return 0;
  /* inside a chain's loop only band buffers die; the whole tensors it uses, after it */
  if (chain ? bf->kind == FV_BUF_BAND || bf->last < chain->first_step || bf->last > chain->last_step
            : bf->last != s || (in_chain && bf->kind != FV_BUF_BAND))
    return 0;
  for (int o2 = 0; o2 < plan->num_bufs; o2++)  /* an in-place output now lives in these bytes */
    if (plan->bufs[o2].inplace_of == b) return 0;
  return 1;
}

/* fv_arena_poison (FV_ARENA_POISON): the bytes of what dies after each step. */
static fv_status emit_poison(const emitter *e, fv_error *err) {
  const fv_mem_plan *plan = e->plan;
  FILE *c = e->c;
  fv_status st = put(e, "poison_head", NULL, err);
  const int num_chains = e->o->tiles ? e->o->tiles->num_chains : 0;
  for (int s = -num_chains; !st && s < plan->num_steps; s++) {
    int any = 0;
    for (int b = 0; b < plan->num_bufs; b++) {
      if (!dies_at(e, b, s)) continue;
      if (!any) fprintf(c, "  case %d:\n", s), any = 1;
      fprintf(c, "    memset(arena + %lld, 0xa5, %lld);\n", (long long)plan->bufs[b].offset, (long long)plan->bufs[b].bytes);
    }
    if (any) fputs("    break;\n", c);
  }
  return st ? st : put(e, "poison_tail", NULL, err);
}

/* model_run's first step: each graph input into the arena, sanitised as the
 * interpreter does (a frame-sized one edge-padded to the graph's size first,
 * as fovea run pads); the inputs' tensors into ins. */
static fv_status emit_input_copies(const emitter *e, int *ins, int *nin, fv_error *err) {
  const fv_graph *g = e->g;
  const fv_mem_plan *plan = e->plan;
  FILE *c = e->c;
  int k = 0;
  fputs("  {\n    FV_LAYER_BEGIN();\n", c);
  for (int i = 0; i < g->num_inputs; i++) {
    int t = g->inputs[i];
    if (fv_emit_is_state_io(g, t)) continue;
    ins[(*nin)++] = t;
    char expr[160];
    if (plan->tensor_buf[t] < 0 || plan->bufs[plan->tensor_buf[t]].region == FV_REGION_IO) {  /* read in place (its Sanitize node) */
      k++;
      continue;
    }
    fv_emit_buf_expr(e, t, expr, sizeof expr);
    if (g->tensors[t].storage != FV_STORE_F32)  /* lowering keeps the interface float32 */
      return fv_fail(err, FV_ERR_ARG, "%s: graph input \"%s\" is not stored as float32", g->path, g->tensors[t].name);
    if (fv_emit_is_frame_io(g, e->o->frame, t)) {
      int64_t d[4];
      fv_tensor_dims4(&g->tensors[t], d);
      fprintf(c, "    fv_window_gather(&model_frame, %lld, inputs[%d], (float *)(%s));  /* %s */\n", (long long)(d[0] * d[1]),
              k++, expr, g->tensors[t].name);
      fprintf(c, "    fv_sanitize_f32_%s((const float *)(%s), %lld, (float *)(%s));\n", fv_emit_uk_ref_isa(e), expr,
              (long long)fv_tensor_count(&g->tensors[t]), expr);
    } else {
      fprintf(c, "    fv_sanitize_f32_%s(inputs[%d], %lld, (float *)(%s));  /* %s */\n", fv_emit_uk_ref_isa(e), k++,
              (long long)fv_tensor_count(&g->tensors[t]), expr, g->tensors[t].name);
    }
  }
  fprintf(c, "    FV_LAYER_END(%d);\n  }\n", plan->num_steps);
  return FV_OK;
}

/* The recurrent state planned in the arena, into its slot for the next frame. */
static void emit_state_copies(const emitter *e) {
  const fv_graph *g = e->g;
  const fv_mem_plan *plan = e->plan;
  for (int i = 0; i < g->num_states; i++) {
    int bo = plan->tensor_buf[g->states[i].output], bi = plan->tensor_buf[g->states[i].input];
    if (bo < 0 || bi < 0 || !plan->bufs[bo].state_copy) continue;
    char off_in[96], off_out[96];
    fv_emit_off_name(g, g->states[i].input, off_in, sizeof off_in);
    fv_emit_off_name(g, g->states[i].output, off_out, sizeof off_out);
    fprintf(e->c, "    memcpy(S + %s, A + %s, %lld);  /* state for the next frame */\n", off_in, off_out,
            (long long)plan->bufs[bo].bytes);
  }
}

/* Frame-sized output t (expression expr), cropped to the caller's frame row by row. */
static void emit_cropped_output(emitter *e, const fv_tensor *ts, const char *expr, int k) {
  FILE *c = e->c;
  int64_t d[4];
  fv_tensor_dims4(ts, d);
  const fv_window *f = e->o->frame;
  char fb[40];
  if (ts->storage == FV_STORE_F32) {
    fprintf(c, "    fv_window_scatter(&model_frame, %lld, %s, outputs[%d], 0, 0, %d, %d);  /* %s */\n",
            (long long)(d[0] * d[1]), expr, k, f->frame_w, f->frame_h, ts->name);
    return;
  }
  fprintf(c, "    for (int r = 0; r < %lld; r++) {  /* %s: row r %% %d of plane r / %d */\n", (long long)(d[0] * d[1] * f->frame_h),
          ts->name, f->frame_h, f->frame_h);
  fprintf(c, "      const size_t from = ((size_t)(r / %d) * %d + (size_t)(r %% %d)) * %d, to = (size_t)r * %d;\n", f->frame_h, f->h,
          f->frame_h, f->w, f->frame_w);
  if (ts->storage == FV_STORE_S8)
    fprintf(c, "      fv_dequantize_s8_ref(%s + from, %d, %s, %d, outputs[%d] + to);\n", expr, f->frame_w,
            fv_emit_float_lit(ts->q.scale, fb), ts->q.zero_point, k), e->used |= K_QUANTIZE;
  else fprintf(c, "      fv_f16_to_f32_ref(%s + from, %d, outputs[%d] + to);\n", expr, f->frame_w, k), e->used |= K_FP16;
  fputs("    }\n", c);
}

/* model_run's last step: each graph output out of the arena, as float32; the
 * outputs' tensors into outs. */
static void emit_output_copies(emitter *e, int *outs, int *nout) {
  const fv_graph *g = e->g;
  const fv_mem_plan *plan = e->plan;
  FILE *c = e->c;
  int k = 0;
  for (int i = 0; i < g->num_outputs; i++) {
    int t = g->outputs[i];
    if (fv_emit_is_state_io(g, t)) continue;
    outs[(*nout)++] = t;
    char expr[160], fb[40];
    if (plan->tensor_buf[t] >= 0 && plan->bufs[plan->tensor_buf[t]].region == FV_REGION_IO) {  /* written in place */
      k++;
      continue;
    }
    fv_emit_buf_expr(e, t, expr, sizeof expr);
    const fv_tensor *ts = &g->tensors[t];
    if (fv_emit_is_frame_io(g, e->o->frame, t)) emit_cropped_output(e, ts, expr, k++);
    else if (ts->storage == FV_STORE_S8)
      fprintf(c, "    fv_dequantize_s8_ref(%s, %lld, %s, %d, outputs[%d]);  /* %s */\n", expr, (long long)fv_tensor_count(ts),
              fv_emit_float_lit(ts->q.scale, fb), ts->q.zero_point, k++, ts->name), e->used |= K_QUANTIZE;
    else if (ts->storage == FV_STORE_F16)
      fprintf(c, "    fv_f16_to_f32_ref(%s, %lld, outputs[%d]);  /* %s */\n", expr, (long long)fv_tensor_count(ts), k++, ts->name),
          e->used |= K_FP16;
    else fprintf(c, "    memcpy(outputs[%d], %s, %lld);  /* %s */\n", k++, expr, (long long)fv_tensor_count(ts) * 4, ts->name);
  }
  fprintf(c, "    FV_LAYER_END(%d);\n  }\n  return 0;\n}\n\n", plan->num_steps + 1);
}

static void emit_io_table(FILE *c, const fv_graph *g, const fv_window *frame, const char *name, const int *ts, int n) {
  fprintf(c, "static const fv_model_io %s[%d] = {\n", name, n ? n : 1);
  for (int i = 0; i < n; i++) {
    int64_t d[4];
    fv_tensor_dims4(&g->tensors[ts[i]], d);
    if (fv_emit_is_frame_io(g, frame, ts[i])) d[2] = frame->frame_h, d[3] = frame->frame_w;  /* the caller's frame */
    const char *b = fv_emit_binding_of(g, ts[i]);
    fprintf(c, "  {\"%s\", {%lld, %lld, %lld, %lld}, %s%s%s, %d},\n", g->tensors[ts[i]].name, (long long)d[0],
            (long long)d[1], (long long)d[2], (long long)d[3], b ? "\"" : "", b ? b : "NULL", b ? "\"" : "",
            fv_emit_is_state_io(g, ts[i]));
  }
  fputs("};\n", c);
}

/* model_run around the layers in body, the I/O tables and the fv_model record. */
static fv_status emit_run(emitter *e, FILE *body, fv_error *err) {
  const fv_graph *g = e->g;
  int nin = 0, nout = 0;
  int *ins = malloc(sizeof(int) * (size_t)(g->num_inputs + 1)), *outs = malloc(sizeof(int) * (size_t)(g->num_outputs + 1));
  fv_status st = ins && outs ? put(e, "run_head", NULL, err) : fv_fail(err, FV_ERR_NOMEM, "%s: out of memory", g->path);
  if (!st) st = emit_input_copies(e, ins, &nin, err);
  size_t body_size;
  char *body_text = st ? NULL : fv_emit_slurp(body, &body_size);
  if (!st && !body_text) st = fv_fail(err, FV_ERR_IO, "%s: cannot read back the generated code", e->dir);
  if (!st) {
    fwrite(body_text, 1, body_size, e->c);
    fputs("\n  {\n    FV_LAYER_BEGIN();\n", e->c);
    emit_state_copies(e);
    emit_output_copies(e, outs, &nout);
    emit_io_table(e->c, g, e->o->frame, "model_inputs", ins, nin);
    emit_io_table(e->c, g, e->o->frame, "model_outputs", outs, nout);
    char num_in[16], num_out[16], align[16];
    snprintf(num_in, sizeof num_in, "%d", nin), snprintf(num_out, sizeof num_out, "%d", nout);
    snprintf(align, sizeof align, "%d", FV_PLAN_ALIGN);
    const fv_template_var vars[] = {{"MODEL_NAME", e->o->model_name}, {"PRECISION", e->o->precision}, {"NUM_INPUTS", num_in},
                                    {"NUM_OUTPUTS", num_out}, {"ALIGN", align}, {NULL, NULL}};
    st = put(e, "model", vars, err);
  }
  free(body_text);
  free(ins);
  free(outs);
  return st;
}

fv_status fv_emit_model_c(emitter *e, FILE *body, fv_error *err) {
  fv_status st = emit_head(e, err);
  if (st) return st;
  emit_offsets(e);
  if (!st) st = put(e, "macros", NULL, err);
  if (!st) st = emit_layer_table(e, err);
  if (!st) st = put(e, "context", NULL, err);
  if (!st && (e->used & K_CONV_F32_FAST)) st = emit_conv_runner(e, "f32", "float", "fv_conv2d_params", err);
  if (!st && (e->used & K_CONV_F16_FAST)) st = emit_conv_runner(e, "f16", "uint16_t", "fv_conv2d_params", err);
  if (!st && (e->used & K_CONV_S8_FAST)) st = emit_conv_runner(e, "s8", "int8_t", "fv_conv2d_s8_params", err);
  if (!st && (e->used & (K_UK_ANY & ~K_UK_DIRECT))) st = emit_ukernels(e, err);
  if (!st) st = put(e, "workers", NULL, err);
  if (!st) emit_reset(e);
  if (!st) st = put(e, "init", NULL, err);
  if (!st) st = emit_poison(e, err);
  return st ? st : emit_run(e, body, err);
}

fv_status fv_emit_model_h(const emitter *e, const char *dir, fv_error *err) {
  const fv_mem_plan *plan = e->plan;
  char align[16], scratch[24], arena[24], state[24];
  snprintf(align, sizeof align, "%d", FV_PLAN_ALIGN);
  snprintf(scratch, sizeof scratch, "%lld", (long long)aligned((int64_t)e->scratch));
  snprintf(arena, sizeof arena, "%lld", (long long)(aligned(plan->arena_size) + 1));
  snprintf(state, sizeof state, "%lld", (long long)(plan->state_size ? plan->state_size : 1));
  const fv_template_var vars[] = {{"MODEL_NAME", e->o->model_name}, {"SOURCE", e->o->source}, {"ALIGN", align},
                                  {"SCRATCH_BYTES", scratch}, {"ARENA_BYTES", arena}, {"STATE_BYTES", state}, {NULL, NULL}};
  return fv_emit_template_file(dir, "model.h", "model.h.in", vars, err);
}
