/* Precision assignment and int8 lowering (docs/numerics.md). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fovea/fp16.h"
#include "lower_s8.h"
#include "shape.h"

void fv_s8_node_free(fv_s8_node *s) {
  if (!s) return;
  free(s->weights);
  free(s->weight_scales);
  free(s->bias);
  free(s->rq_pos);
  if (s->rq_neg != s->rq_pos) free(s->rq_neg);
  free(s->rq_by_count);
  free(s->consts[0]);
  free(s->consts[1]);
  free(s);
}

/* Operators that must run in the model's precision, never at the boundary. */
static int forces_core(fv_op op) { return (fv_op_traits_of(op)->flags & FV_OPF_CORE) != 0; }

static int is_state_output(const fv_graph *g, int t) {
  for (int i = 0; i < g->num_states; i++)
    if (g->states[i].output == t) return 1;
  return 0;
}

static int is_state_input(const fv_graph *g, int t) {
  for (int i = 0; i < g->num_states; i++)
    if (g->states[i].input == t) return 1;
  return 0;
}

/* stage[n]: 1 input stage, 2 output stage, 0 core. */
static void boundary_stages(const fv_graph *g, char *stage) {
  char *float_in = calloc((size_t)g->num_tensors, 1);
  if (!float_in) return;
  for (int t = 0; t < g->num_tensors; t++) float_in[t] = g->tensors[t].data != NULL;
  for (int i = 0; i < g->num_inputs; i++) float_in[g->inputs[i]] = !is_state_input(g, g->inputs[i]);
  for (int n = 0; n < g->num_nodes; n++) {
    const fv_node *nd = &g->nodes[n];
    stage[n] = 0;
    if (nd->dead || forces_core(nd->op)) continue;
    int all = 1;
    for (int k = 0; k < nd->num_inputs; k++) all &= nd->inputs[k] < 0 || float_in[nd->inputs[k]];
    if (all) stage[n] = 1, float_in[nd->outputs[0]] = 1;
  }
  for (int n = g->num_nodes - 1; n >= 0; n--) {
    const fv_node *nd = &g->nodes[n];
    int t = nd->outputs[0];
    if (nd->dead || stage[n] || forces_core(nd->op) || is_state_output(g, t)) continue;
    int ok = 1, used = fv_graph_is_output(g, t);
    for (int m = n + 1; m < g->num_nodes; m++) {
      const fv_node *c = &g->nodes[m];
      if (c->dead) continue;
      for (int k = 0; k < c->num_inputs; k++)
        if (c->inputs[k] == t) used = 1, ok &= stage[m] == 2;
    }
    if (ok && used) stage[n] = 2;
  }
  free(float_in);
}

static int const_operand(const fv_graph *g, const fv_node *n, int k) {
  return k < n->num_inputs && n->inputs[k] >= 0 && g->tensors[n->inputs[k]].data != NULL;
}

/* Operators with an integer rule in docs/numerics.md (the s8 column of ops.def). */
static int has_s8_rule(const fv_graph *g, const fv_node *n) {
  switch (fv_op_traits_of(n->op)->s8) {
  case FV_S8R_NONE: return 0;
  case FV_S8R_LUT_IF_UNARY: return n->num_inputs == 1;
  case FV_S8R_MUL_BY_CONST: return const_operand(g, n, 1);
  case FV_S8R_PASS_NEAREST: return n->attrs.resize_mode == FV_RESIZE_NEAREST;
  default: return 1;
  }
}

void fv_graph_set_precision(fv_graph *g, fv_precision_mode mode, const fv_storage *choice) {
  char *stage = calloc((size_t)g->num_nodes + 1, 1);
  if (stage) boundary_stages(g, stage);
  for (int n = 0; n < g->num_nodes; n++) {
    fv_node *nd = &g->nodes[n];
    fv_storage p = FV_STORE_F32;
    if (!nd->dead && stage && !stage[n]) {
      if (mode == FV_MODE_FP16) p = FV_STORE_F16;
      else if (mode == FV_MODE_INT8) p = FV_STORE_S8;
      else if (mode == FV_MODE_MIXED) p = choice ? choice[n] : FV_STORE_S8;
      if (p == FV_STORE_S8 && !has_s8_rule(g, nd)) p = FV_STORE_F32;
    }
    nd->precision = p;
    if (!nd->dead) g->tensors[nd->outputs[0]].storage = p;  /* a dead fused node may share it */
    free(nd->f16_weights);
    nd->f16_weights = NULL;
    if (p == FV_STORE_F16 && nd->op == FV_OP_CONV) {  /* weights rounded once */
      const fv_tensor *w = &g->tensors[nd->inputs[1]];
      size_t num = (size_t)fv_tensor_count(w);
      if ((nd->f16_weights = malloc(num * sizeof(float)))) {
        memcpy(nd->f16_weights, w->data, num * sizeof(float));
        fv_round_f16_ref(nd->f16_weights, num);
      }
    }
  }
  for (int i = 0; i < g->num_inputs; i++) g->tensors[g->inputs[i]].storage = FV_STORE_F32;
  for (int i = 0; i < g->num_states; i++)
    g->tensors[g->states[i].input].storage = g->tensors[g->states[i].output].storage;
  free(stage);
}

void fv_qparams_from_range(float lo, float hi, float *scale, int32_t *zero_point) {
  double l = lo < 0 ? lo : 0, h = hi > 0 ? hi : 0;
  if (!(h - l > 1e-30) || !isfinite(h - l)) {  /* zero or broken range: keep 0 exact */
    *scale = 1.0f / 256.0f;
    *zero_point = 0;
    return;
  }
  double s = (h - l) / 255.0;
  double zp = round(-128.0 - l / s);
  *scale = (float)s;
  *zero_point = (int32_t)(zp < -128 ? -128 : zp > 127 ? 127 : zp);
}

int fv_requant_from_double(double multiplier, fv_requant *q) {
  if (!(multiplier >= 0) || !isfinite(multiplier) || multiplier >= 1073741824.0) return -1;
  if (multiplier == 0) {
    *q = (fv_requant){0, 31};
    return 0;
  }
  int e;
  double f = frexp(multiplier, &e);  /* multiplier = f * 2^e, f in [0.5, 1) */
  int64_t m = llround(f * 2147483648.0);
  int n = 31 - e;
  if (m == ((int64_t)1 << 31)) m >>= 1, n--;
  if (n > 62) m = llround(ldexp(multiplier, 62)), n = 62;  /* tiny multipliers keep fewer bits, rounded once */
  if (n < 1) return -1;
  q->m = (int32_t)m;
  q->n = n;
  return 0;
}

#define NODE_ERR(st, ...) node_err(g, nd, err, st, __VA_ARGS__)
static fv_status node_err(const fv_graph *g, const fv_node *nd, fv_error *err, fv_status st, const char *what,
                          const char *detail) {
  return fv_fail(err, st, "%s: node \"%s\" (%s): %s%s", g->path, nd->name, fv_op_name(nd->op), what, detail ? detail : "");
}

static int8_t quantize_value(float v, float scale, int32_t zp) {
  int8_t q;
  fv_quantize_s8_ref(&v, 1, scale, zp, &q);
  return q;
}

static fv_status alloc_s8(const fv_graph *g, fv_node *nd, fv_error *err) {
  fv_s8_node_free(nd->s8);
  nd->s8 = calloc(1, sizeof *nd->s8);
  if (!nd->s8) return NODE_ERR(FV_ERR_NOMEM, "out of memory", NULL);
  nd->s8_free = fv_s8_node_free;
  nd->s8->out_min = -128, nd->s8->out_max = 127;
  return FV_OK;
}

static fv_status lower_conv(const fv_graph *g, fv_node *nd, fv_error *err) {
  const fv_tensor *x = &g->tensors[nd->inputs[0]], *w = &g->tensors[nd->inputs[1]], *y = &g->tensors[nd->outputs[0]];
  const float *bias = nd->num_inputs > 2 && nd->inputs[2] >= 0 ? g->tensors[nd->inputs[2]].data : NULL;
  fv_s8_node *s = nd->s8;
  int oc = (int)w->dims[0];
  int64_t taps = fv_tensor_count(w) / oc;
  if (taps > FV_S8_MAX_TAPS) {
    char d[96];
    snprintf(d, sizeof d, " (%lld taps; the int8 accumulator bound allows %d)", (long long)taps, FV_S8_MAX_TAPS);
    return NODE_ERR(FV_ERR_UNSUPPORTED, "too many taps for int8", d);
  }
  s->weights = malloc((size_t)fv_tensor_count(w));
  s->weight_scales = malloc((size_t)oc * sizeof *s->weight_scales);
  s->bias = malloc((size_t)oc * sizeof *s->bias);
  s->rq_pos = malloc((size_t)oc * sizeof *s->rq_pos);
  int leaky = nd->act.op == FV_UNARY_LEAKY_RELU;
  s->rq_neg = leaky ? malloc((size_t)oc * sizeof *s->rq_neg) : s->rq_pos;
  if (!s->weights || !s->weight_scales || !s->bias || !s->rq_pos || !s->rq_neg) return NODE_ERR(FV_ERR_NOMEM, "out of memory", NULL);
  const float *wf = w->data;
  for (int o = 0; o < oc; o++) {
    float mx = 0;
    for (int64_t k = 0; k < taps; k++) mx = fmaxf(mx, fabsf(wf[o * taps + k]));
    float sw = mx > 0 ? mx / 127.0f : 1.0f;
    s->weight_scales[o] = sw;
    for (int64_t k = 0; k < taps; k++) {
      long q = lround(wf[o * taps + k] / sw);
      s->weights[o * taps + k] = (int8_t)(q < -127 ? -127 : q > 127 ? 127 : q);
    }
    double acc_scale = (double)x->q.scale * sw;
    /* in double: a bias past 2^63 accumulator steps must not reach llround */
    double b = bias ? round(bias[o] / acc_scale) : 0;
    if (isnan(b)) b = 0;
    if (fabs(b) > 1073741824.0) {  /* clamped to +-2^30: reported (fovea calibrate) */
      s->bias_clamped++;
      if (fabs(b) > s->bias_needed) s->bias_needed = fabs(b);
    }
    s->bias[o] = (int32_t)(b < -1073741824.0 ? -1073741824.0 : b > 1073741824.0 ? 1073741824.0 : b);
    double m = acc_scale / y->q.scale;
    if (fv_requant_from_double(m, &s->rq_pos[o]) || (leaky && fv_requant_from_double(m * nd->act.alpha, &s->rq_neg[o])))
      return NODE_ERR(FV_ERR_UNSUPPORTED, "requantization multiplier out of range", NULL);
  }
  if (nd->act.op == FV_UNARY_RELU) s->out_min = y->q.zero_point > -128 ? y->q.zero_point : -128;
  if (nd->act.op == FV_UNARY_CLIP) {
    s->out_min = quantize_value(nd->act.alpha, y->q.scale, y->q.zero_point);
    s->out_max = quantize_value(nd->act.beta, y->q.scale, y->q.zero_point);
  }
  return FV_OK;
}

/* A constant operand of an elementwise op, quantized per tensor, symmetric. */
static fv_status quantize_const(const fv_graph *g, fv_node *nd, int k, int reciprocal, fv_error *err) {
  const fv_tensor *c = &g->tensors[nd->inputs[k]];
  int64_t n = fv_tensor_count(c);
  const float *v = c->data;
  float mx = 0;
  for (int64_t i = 0; i < n; i++) mx = fmaxf(mx, fabsf(reciprocal ? 1.0f / v[i] : v[i]));
  if (!isfinite(mx)) return NODE_ERR(FV_ERR_UNSUPPORTED, "constant operand is not finite", NULL);
  float scale = mx > 0 ? mx / 127.0f : 1.0f;
  int8_t *q = malloc(n > 0 ? (size_t)n : 1);
  if (!q) return NODE_ERR(FV_ERR_NOMEM, "out of memory", NULL);
  for (int64_t i = 0; i < n; i++) q[i] = (int8_t)lroundf((reciprocal ? 1.0f / v[i] : v[i]) / scale);
  nd->s8->consts[k] = q;
  nd->s8->const_scale[k] = scale;
  return FV_OK;
}

static void operand_qparams(const fv_graph *g, const fv_node *nd, int k, float *scale, int32_t *zp) {
  const fv_tensor *t = &g->tensors[nd->inputs[k]];
  if (t->data) *scale = nd->s8->const_scale[k], *zp = 0;
  else *scale = t->q.scale, *zp = t->q.zero_point;
}

static fv_status lower_binary(const fv_graph *g, fv_node *nd, fv_error *err) {
  const fv_tensor *y = &g->tensors[nd->outputs[0]];
  for (int k = 0; k < 2; k++)
    if (const_operand(g, nd, k)) {
      fv_status st = quantize_const(g, nd, k, nd->op == FV_OP_DIV && k == 1, err);
      if (st) return st;
    }
  float sa, sb;
  int32_t za, zb;
  operand_qparams(g, nd, 0, &sa, &za);
  operand_qparams(g, nd, 1, &sb, &zb);
  fv_s8_node *s = nd->s8;
  if (nd->op == FV_OP_MUL || nd->op == FV_OP_DIV) {
    s->mul = (fv_mul_s8_params){za, zb, y->q.zero_point, {0, 0}, -128, 127};
    if (fv_requant_from_double((double)sa * sb / y->q.scale, &s->mul.rq))
      return NODE_ERR(FV_ERR_UNSUPPORTED, "requantization multiplier out of range", NULL);
    return FV_OK;
  }
  double ka = (double)sa / y->q.scale, kb = (double)sb / y->q.scale, mx = fmax(ka, kb);
  int e;
  frexp(mx, &e);
  int n = 30 - e;
  if (n > 62) n = 62;
  if (n < 1 || !isfinite(mx)) return NODE_ERR(FV_ERR_UNSUPPORTED, "input scales too far from the output's", NULL);
  s->add = (fv_add_s8_params){za, zb, y->q.zero_point, (int32_t)llround(ldexp(ka, n)),
                              (int32_t)llround(ldexp(kb, n)) * (nd->op == FV_OP_SUB ? -1 : 1), n, -128, 127};
  return FV_OK;
}

static void lower_lut(const fv_graph *g, fv_node *nd) {
  const fv_tensor *x = &g->tensors[nd->inputs[0]], *y = &g->tensors[nd->outputs[0]];
  fv_activation act = fv_node_activation(nd);
  for (int q = -128; q < 128; q++) {
    float v = x->q.scale * (float)(q - x->q.zero_point);
    float f = nd->op == FV_OP_FLOOR ? floorf(v) : fv_unary_f32(act, v);
    int8_t r;
    if (isnan(f)) r = (int8_t)y->q.zero_point;
    else if (isinf(f)) r = f > 0 ? 127 : -128;
    else r = quantize_value(f, y->q.scale, y->q.zero_point);
    nd->s8->lut[q + 128] = r;
  }
}

/* KernelApply: acc = sum (w - zp_w)(x - zp_x), out = zp_y + requant(acc, M = s_x s_w / s_y)
 * (docs/numerics.md).  M below 64 keeps |acc * M| below 1.84e9 < 2^31 - 2^8 for the
 * most taps (441 * 255^2), so the vector kernels' 32-bit lanes hold the value. */
static fv_status lower_kernel_apply(const fv_graph *g, fv_node *nd, fv_error *err) {
  const fv_tensor *x = &g->tensors[nd->inputs[0]], *w = &g->tensors[nd->inputs[1]], *y = &g->tensors[nd->outputs[0]];
  const double m = (double)x->q.scale * w->q.scale / y->q.scale;
  nd->s8->mul = (fv_mul_s8_params){x->q.zero_point, w->q.zero_point, y->q.zero_point, {0, 0}, -128, 127};
  if (!(m < 64.0) || fv_requant_from_double(m, &nd->s8->mul.rq))
    return NODE_ERR(FV_ERR_UNSUPPORTED, "requantization multiplier out of range (x scale times weight scale over the output's: below 64)", NULL);
  return FV_OK;
}

static int passes_qparams_through(const fv_node *nd) {
  const fv_op_s8_rule r = fv_op_traits_of(nd->op)->s8;
  return r == FV_S8R_PASS || r == FV_S8R_PASS_NEAREST || r == FV_S8R_PAD;
}

static fv_status set_qparams(fv_graph *g, int t, fv_error *err) {
  fv_tensor *ts = &g->tensors[t];
  if (!ts->q.has_range)
    return fv_fail(err, FV_ERR_ARG, "%s: tensor \"%s\" has no calibrated range (run fovea calibrate)", g->path, ts->name);
  fv_qparams_from_range(ts->q.lo, ts->q.hi, &ts->q.scale, &ts->q.zero_point);
  return FV_OK;
}

fv_status fv_graph_lower_s8(fv_graph *g, fv_error *err) {
  /* state inputs are stored at their outputs' scale, so carrying them is a copy */
  for (int i = 0; i < g->num_states; i++) {
    fv_tensor *in = &g->tensors[g->states[i].input];
    const fv_tensor *out = &g->tensors[g->states[i].output];
    in->q.has_range = out->q.has_range, in->q.lo = out->q.lo, in->q.hi = out->q.hi;
    /* an int8 state read only by fp16 layers still needs its scale (for the edge) */
    if (in->storage == FV_STORE_S8 && in->q.has_range)
      fv_qparams_from_range(in->q.lo, in->q.hi, &in->q.scale, &in->q.zero_point);
  }
  for (int n = 0; n < g->num_nodes; n++) {
    fv_node *nd = &g->nodes[n];
    if (nd->dead || nd->precision != FV_STORE_S8) continue;
    for (int k = 0; k < nd->num_inputs; k++) {
      int t = nd->inputs[k];
      if (t < 0 || g->tensors[t].data) continue;
      if (g->tensors[t].storage != FV_STORE_S8 || g->tensors[t].producer < 0) {
        fv_status st = set_qparams(g, t, err);  /* float tensors quantized on this edge */
        if (st) return st;
      }
    }
    fv_tensor *y = &g->tensors[nd->outputs[0]];
    if (passes_qparams_through(nd)) {
      y->q.scale = g->tensors[nd->inputs[0]].q.scale;
      y->q.zero_point = g->tensors[nd->inputs[0]].q.zero_point;
    } else {
      fv_status st = set_qparams(g, nd->outputs[0], err);
      if (st) return st;
    }
    fv_status st = alloc_s8(g, nd, err);
    if (st) return st;
    const fv_tensor *x = &g->tensors[nd->inputs[0]];
    switch (fv_op_traits_of(nd->op)->s8) {
    case FV_S8R_CONV: st = lower_conv(g, nd, err); break;
    case FV_S8R_ADD: case FV_S8R_MUL: case FV_S8R_MUL_BY_CONST: st = lower_binary(g, nd, err); break;
    case FV_S8R_AVGPOOL: {
      int cells = nd->attrs.kernel[0] * nd->attrs.kernel[1];
      nd->s8->rq_by_count = malloc((size_t)cells * sizeof *nd->s8->rq_by_count);
      if (!nd->s8->rq_by_count) return NODE_ERR(FV_ERR_NOMEM, "out of memory", NULL);
      for (int c = 1; c <= cells && !st; c++)
        if (fv_requant_from_double((double)x->q.scale / (c * (double)y->q.scale), &nd->s8->rq_by_count[c - 1]))
          st = NODE_ERR(FV_ERR_UNSUPPORTED, "requantization multiplier out of range", NULL);
      break;
    }
    case FV_S8R_CONCAT:
      for (int k = 0; k < nd->num_inputs && !st; k++) {
        const fv_tensor *in = &g->tensors[nd->inputs[k]];
        nd->s8->in_copy[k] = in->q.scale == y->q.scale && in->q.zero_point == y->q.zero_point;
        if (fv_requant_from_double((double)in->q.scale / y->q.scale, &nd->s8->in_rq[k]))
          st = NODE_ERR(FV_ERR_UNSUPPORTED, "input scales too far from the output's", NULL);
      }
      break;
    case FV_S8R_PAD: nd->s8->pad_value = quantize_value(nd->attrs.pad_value, y->q.scale, y->q.zero_point); break;
    case FV_S8R_PASS: case FV_S8R_PASS_NEAREST: break;
    case FV_S8R_LUT: case FV_S8R_LUT_IF_UNARY: lower_lut(g, nd); break;
    case FV_S8R_KERNEL_APPLY: st = lower_kernel_apply(g, nd, err); break;
    case FV_S8R_NONE: break;  /* has_s8_rule kept it in float */
    }
    if (st) return st;
  }
  for (int i = 0; i < g->num_states; i++) {
    const fv_tensor *in = &g->tensors[g->states[i].input], *out = &g->tensors[g->states[i].output];
    if (out->storage == FV_STORE_S8 && (in->q.scale != out->q.scale || in->q.zero_point != out->q.zero_point))
      return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: state \"%s\" has another scale than \"%s\"", g->path, in->name, out->name);
  }
  return FV_OK;
}
