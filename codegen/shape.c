/* Shape inference and constant folding, node by node in schedule order.  The
 * shape chains PyTorch emits (Shape, Gather, Unsqueeze, Concat, Cast...) fold
 * to constants here, so Resize scales and Reshape targets become plain values. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "../runtime/kernels/kernel_apply.h"
#include "ir.h"
#include "shape.h"

#define NODE_FAIL(st, ...) node_fail(g, n, err, st, __VA_ARGS__)

static fv_status node_fail(const fv_graph *g, const fv_node *n, fv_error *err, fv_status st,
                           const char *fmt, ...) __attribute__((format(printf, 5, 6)));
static fv_status node_fail(const fv_graph *g, const fv_node *n, fv_error *err, fv_status st,
                           const char *fmt, ...) {
  char what[400];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(what, sizeof what, fmt, ap);
  va_end(ap);
  return fv_fail(err, st, "%s: node \"%s\" (%s): %s", g->path, n->name, fv_op_name(n->op), what);
}

static fv_tensor *in_t(fv_graph *g, const fv_node *n, int k) {
  return k < n->num_inputs && n->inputs[k] >= 0 ? &g->tensors[n->inputs[k]] : NULL;
}

static size_t elem_size(fv_dtype d) { return d == FV_DTYPE_INT64 ? 8 : 4; }

static double get(const fv_tensor *t, int64_t i) {
  return t->dtype == FV_DTYPE_INT64 ? (double)((int64_t *)t->data)[i] : ((float *)t->data)[i];
}
static int64_t get_int(const fv_tensor *t, int64_t i) {
  return t->dtype == FV_DTYPE_INT64 ? ((int64_t *)t->data)[i] : (int64_t)((float *)t->data)[i];
}

/* Constant operand as int64 values; NULL when not constant. */
static const fv_tensor *const_input(fv_graph *g, const fv_node *n, int k) {
  fv_tensor *t = in_t(g, n, k);
  return t && t->data ? t : NULL;
}

static fv_status alloc_const(fv_graph *g, const fv_node *n, fv_tensor *out, fv_dtype dt, fv_error *err) {
  int64_t count = fv_tensor_count(out);
  out->dtype = dt;
  out->data = calloc((size_t)(count > 0 ? count : 1), elem_size(dt));
  return out->data ? FV_OK : NODE_FAIL(FV_ERR_NOMEM, "out of memory");
}

static void set_shape(fv_tensor *t, int rank, const int64_t *dims) {
  t->rank = rank;
  for (int i = 0; i < rank; i++) t->dims[i] = dims[i];
}

static int norm_axis(int axis, int rank) { return axis < 0 ? axis + rank : axis; }

static fv_status broadcast(fv_graph *g, const fv_node *n, const fv_tensor *a, const fv_tensor *b,
                           fv_tensor *y, fv_error *err) {
  int rank = a->rank > b->rank ? a->rank : b->rank;
  int64_t d[FV_IR_MAX_RANK];
  for (int i = 0; i < rank; i++) {
    int ia = i - (rank - a->rank), ib = i - (rank - b->rank);
    int64_t da = ia >= 0 ? a->dims[ia] : 1, db = ib >= 0 ? b->dims[ib] : 1;
    if (da != db && da != 1 && db != 1)
      return NODE_FAIL(FV_ERR_SHAPE, "cannot broadcast dim %d: %lld vs %lld", i, (long long)da, (long long)db);
    d[i] = da == 1 ? db : da;
  }
  set_shape(y, rank, d);
  return FV_OK;
}

static double fold_binary(fv_op op, double a, double b, int integer) {
  switch (op) {
  case FV_OP_ADD: return a + b;
  case FV_OP_SUB: return a - b;
  case FV_OP_MUL: return a * b;
  case FV_OP_DIV: return integer ? (b != 0 ? (double)((int64_t)a / (int64_t)b) : 0) : a / b;
  case FV_OP_MAX: return a > b ? a : b;
  case FV_OP_MIN: return a < b ? a : b;
  case FV_OP_POW: return pow(a, b);
  case FV_OP_MOD: {  /* fmod = 0: the result takes the divisor's sign */
    double r = b != 0 ? fmod(a, b) : 0;
    return r != 0 && (r < 0) != (b < 0) ? r + b : r;
  }
  default: return a;
  }
}

static int is_binary(fv_op op) { return fv_op_traits_of(op)->ew == FV_EW_BINARY; }

/* The unary kernel of n (ops.def), with its alpha and beta: Pow's exponent and
 * the others' parameters.  Floor folds through floor() in fold_elementwise. */
fv_activation fv_node_activation(const fv_node *n) {
  fv_activation a = {fv_op_traits_of(n->op)->unary, n->attrs.alpha, n->attrs.beta};
  return a;
}

/* Elementwise ops on constants, in double for floats and int64 for ints. */
static fv_status fold_elementwise(fv_graph *g, fv_node *n, fv_error *err) {
  fv_tensor *y = &g->tensors[n->outputs[0]];
  const fv_tensor *a = in_t(g, n, 0), *b = is_binary(n->op) ? in_t(g, n, 1) : NULL;
  int integer = a->dtype == FV_DTYPE_INT64 && (!b || b->dtype == FV_DTYPE_INT64);
  fv_status st = alloc_const(g, n, y, integer ? FV_DTYPE_INT64 : FV_DTYPE_FLOAT32, err);
  if (st) return st;
  int64_t count = fv_tensor_count(y);
  for (int64_t i = 0; i < count; i++) {
    /* index into each operand through broadcasting */
    int64_t rem = i, ia = 0, ib = 0, sa = 1, sb = 1;
    for (int d = y->rank - 1; d >= 0; d--) {
      int64_t idx = rem % y->dims[d];
      rem /= y->dims[d];
      int da = d - (y->rank - a->rank);
      if (da >= 0) { if (a->dims[da] != 1) ia += idx * sa; sa *= a->dims[da]; }
      if (b) {
        int db = d - (y->rank - b->rank);
        if (db >= 0) { if (b->dims[db] != 1) ib += idx * sb; sb *= b->dims[db]; }
      }
    }
    double v;
    if (b) v = fold_binary(n->op, get(a, ia), get(b, ib), integer);
    else if (n->op == FV_OP_FLOOR) v = floor(get(a, ia));
    else v = fv_unary_f32(fv_node_activation(n), (float)get(a, ia));
    if (integer) ((int64_t *)y->data)[i] = b ? (int64_t)v : get_int(a, ia);
    else ((float *)y->data)[i] = (float)v;
  }
  return FV_OK;
}

/* auto_pad SAME_UPPER/SAME_LOWER: out = ceil(in / stride), the padding split with
 * the odd one at the end (UPPER) or the start (LOWER), as ONNX defines it. */
static void same_pads(fv_attrs *at, const int64_t in[2], const int span[2]) {
  if (at->auto_pad == FV_AUTO_PAD_EXPLICIT) return;
  for (int i = 0; i < 2; i++) {
    int64_t out = (in[i] + at->stride[i] - 1) / at->stride[i];
    int64_t total = (out - 1) * at->stride[i] + span[i] - in[i];
    if (total < 0) total = 0;
    int64_t small = total / 2, big = total - small;
    at->pads[i] = (int)(at->auto_pad == FV_AUTO_PAD_SAME_UPPER ? small : big);
    at->pads[2 + i] = (int)(at->auto_pad == FV_AUTO_PAD_SAME_UPPER ? big : small);
  }
}

/* The kernels of these operators index one image: a batch would be half computed. */
static fv_status batch_one(fv_graph *g, const fv_node *n, const fv_tensor *x, fv_error *err) {
  if (x->rank == 4 && x->dims[0] != 1)
    return NODE_FAIL(FV_ERR_UNSUPPORTED, "batch %lld (supported: batch 1)", (long long)x->dims[0]);
  return FV_OK;
}

static fv_status infer_conv(fv_graph *g, fv_node *n, fv_error *err) {
  const fv_tensor *x = in_t(g, n, 0), *w = const_input(g, n, 1), *b = n->num_inputs > 2 ? in_t(g, n, 2) : NULL;
  fv_attrs *at = &n->attrs;
  if (x->rank != 4) return NODE_FAIL(FV_ERR_UNSUPPORTED, "input must be 4-D NCHW (is %d-D)", x->rank);
  if (!w || w->rank != 4) return NODE_FAIL(FV_ERR_UNSUPPORTED, "weights must be a constant 4-D tensor");
  if (b && (!b->data || b->rank != 1 || b->dims[0] != w->dims[0]))
    return NODE_FAIL(FV_ERR_UNSUPPORTED, "bias must be a constant of %lld values", (long long)w->dims[0]);
  if (at->group != 1) return NODE_FAIL(FV_ERR_UNSUPPORTED, "group %d (supported: group 1)", at->group);
  if (w->dims[1] != x->dims[1])
    return NODE_FAIL(FV_ERR_SHAPE, "weights expect %lld input channels, input has %lld",
                     (long long)w->dims[1], (long long)x->dims[1]);
  if ((at->kernel[0] && at->kernel[0] != w->dims[2]) || (at->kernel[1] && at->kernel[1] != w->dims[3]))
    return NODE_FAIL(FV_ERR_SHAPE, "kernel_shape does not match the weights");
  at->kernel[0] = (int)w->dims[2], at->kernel[1] = (int)w->dims[3];
  if (at->stride[0] >= 1 && at->stride[1] >= 1 && at->dilation[0] >= 1 && at->dilation[1] >= 1) {
    int span[2] = {at->dilation[0] * (at->kernel[0] - 1) + 1, at->dilation[1] * (at->kernel[1] - 1) + 1};
    same_pads(at, x->dims + 2, span);
  }
  if (at->stride[0] < 1 || at->stride[1] < 1 || at->stride[0] > 2 || at->stride[1] > 2 ||
      at->dilation[0] < 1 || at->dilation[1] < 1)
    return NODE_FAIL(FV_ERR_UNSUPPORTED, "strides %dx%d dilation %dx%d (supported: stride 1 or 2, dilation >= 1)",
                     at->stride[0], at->stride[1], at->dilation[0], at->dilation[1]);
  int64_t d[4] = {x->dims[0], w->dims[0], 0, 0};
  for (int i = 0; i < 2; i++) {
    int64_t span = (int64_t)at->dilation[i] * (at->kernel[i] - 1) + 1;
    int64_t padded = x->dims[2 + i] + at->pads[i] + at->pads[2 + i];
    if (padded < span) return NODE_FAIL(FV_ERR_SHAPE, "kernel larger than the padded input");
    d[2 + i] = (padded - span) / at->stride[i] + 1;
  }
  set_shape(&g->tensors[n->outputs[0]], 4, d);
  n->macs = d[1] * d[2] * d[3] * x->dims[1] * at->kernel[0] * at->kernel[1];
  n->params = fv_tensor_count(w) + (b ? b->dims[0] : 0);
  return FV_OK;
}

static fv_status infer_pool(fv_graph *g, fv_node *n, fv_error *err) {
  const fv_tensor *x = in_t(g, n, 0);
  fv_attrs *at = &n->attrs;
  /* 1-D: [N, C, L] is seen by the kernels as [1, N, C, L] (dims right-aligned),
   * which a window of height 1 pools row by row, as [N, C, 1, L] would be */
  int one_d = at->pool1d && x->rank == 3;
  if (x->rank != 4 && !one_d) return NODE_FAIL(FV_ERR_UNSUPPORTED, "input must be 4-D NCHW (or 3-D with a 1-D window)");
  if (at->pool1d && !one_d) return NODE_FAIL(FV_ERR_SHAPE, "1-D window on a %d-D input", x->rank);
  if (at->kernel[0] < 1 || at->kernel[1] < 1) return NODE_FAIL(FV_ERR_UNSUPPORTED, "kernel_shape is required");
  if (at->dilation[0] != 1 || at->dilation[1] != 1) return NODE_FAIL(FV_ERR_UNSUPPORTED, "dilated pooling");
  /* divided by below */
  if (at->stride[0] < 1 || at->stride[1] < 1)
    return NODE_FAIL(FV_ERR_FORMAT, "strides %dx%d (must be >= 1)", at->stride[0], at->stride[1]);
  int64_t hw[2] = {one_d ? 1 : x->dims[2], x->dims[x->rank - 1]};
  same_pads(at, hw, at->kernel);
  int64_t d[4] = {x->dims[0], x->dims[1], 0, 0};
  for (int i = 0; i < 2; i++) {
    int64_t in = hw[i], span = in + at->pads[i] + at->pads[2 + i] - at->kernel[i], st = at->stride[i];
    /* floor or ceil of span / stride, span may be negative with ceil_mode (ONNX, PyTorch) */
    int64_t q = span >= 0 ? span / st : -((-span + st - 1) / st);
    if (at->ceil_mode && q * st < span) q++;
    int64_t out = q + 1;
    if (out < 1) return NODE_FAIL(FV_ERR_SHAPE, "window larger than the padded input");
    /* the last window must start inside the input or its leading padding */
    if (at->ceil_mode && (out - 1) * at->stride[i] >= in + at->pads[i]) out--;
    d[2 + i] = out;
  }
  if (one_d) d[2] = d[3];
  set_shape(&g->tensors[n->outputs[0]], one_d ? 3 : 4, d);
  return FV_OK;
}

static fv_status infer_resize(fv_graph *g, fv_node *n, fv_error *err) {
  const fv_tensor *x = in_t(g, n, 0), *scales = NULL, *sizes = NULL;
  if (n->op == FV_OP_UPSAMPLE || g->opset < 11) scales = const_input(g, n, 1);
  else {
    scales = n->num_inputs > 2 && in_t(g, n, 2) ? const_input(g, n, 2) : NULL;
    sizes = n->num_inputs > 3 && in_t(g, n, 3) ? const_input(g, n, 3) : NULL;
    if (scales && fv_tensor_count(scales) == 0) scales = NULL;
  }
  if (x->rank != 4) return NODE_FAIL(FV_ERR_UNSUPPORTED, "input must be 4-D NCHW");
  int64_t d[4];
  double s[4];
  if (sizes && fv_tensor_count(sizes) == 4) {
    for (int i = 0; i < 4; i++) d[i] = get_int(sizes, i), s[i] = (double)d[i] / (double)x->dims[i];
  } else if (scales && fv_tensor_count(scales) == 4) {
    for (int i = 0; i < 4; i++) s[i] = get(scales, i), d[i] = (int64_t)floor((double)x->dims[i] * s[i]);
  } else {
    return NODE_FAIL(FV_ERR_UNSUPPORTED, "scales or sizes must be constant with 4 values");
  }
  if (d[0] != x->dims[0] || d[1] != x->dims[1] || d[2] < 1 || d[3] < 1)
    return NODE_FAIL(FV_ERR_UNSUPPORTED, "only the spatial dims may be resized");
  n->attrs.scale_h = (float)s[2], n->attrs.scale_w = (float)s[3];
  set_shape(&g->tensors[n->outputs[0]], 4, d);
  return FV_OK;
}

static fv_status infer_concat(fv_graph *g, fv_node *n, fv_error *err) {
  const fv_tensor *a = in_t(g, n, 0);
  fv_tensor *y = &g->tensors[n->outputs[0]];
  int axis = norm_axis(n->attrs.axis, a->rank);
  if (axis < 0 || axis >= a->rank) return NODE_FAIL(FV_ERR_SHAPE, "axis %d out of range", n->attrs.axis);
  int64_t d[FV_IR_MAX_RANK];
  memcpy(d, a->dims, sizeof d);
  d[axis] = 0;
  int all_const = 1;
  for (int k = 0; k < n->num_inputs; k++) {
    const fv_tensor *t = in_t(g, n, k);
    if (!t || t->rank != a->rank) return NODE_FAIL(FV_ERR_SHAPE, "inputs of different ranks");
    for (int i = 0; i < a->rank; i++)
      if (i != axis && t->dims[i] != a->dims[i])
        return NODE_FAIL(FV_ERR_SHAPE, "input %d has dim %d = %lld, input 0 has %lld", k, i,
                         (long long)t->dims[i], (long long)a->dims[i]);
    d[axis] += t->dims[axis];
    all_const &= t->data != NULL;
  }
  n->attrs.axis = axis;
  set_shape(y, a->rank, d);
  if (!all_const) return FV_OK;
  fv_status st = alloc_const(g, n, y, a->dtype, err);
  if (st) return st;
  int64_t outer = 1, inner = 1;
  for (int i = 0; i < axis; i++) outer *= d[i];
  for (int i = axis + 1; i < a->rank; i++) inner *= d[i];
  size_t es = elem_size(a->dtype);
  int64_t off = 0;
  for (int k = 0; k < n->num_inputs; k++) {
    const fv_tensor *t = in_t(g, n, k);
    if (t->dtype != a->dtype) return NODE_FAIL(FV_ERR_UNSUPPORTED, "constant inputs of mixed types");
    int64_t run = t->dims[axis] * inner;
    for (int64_t o = 0; o < outer; o++)
      memcpy((char *)y->data + (size_t)(o * d[axis] * inner + off) * es,
             (char *)t->data + (size_t)(o * run) * es, (size_t)run * es);
    off += run;
  }
  return FV_OK;
}

/* Slice: fills attrs.slice_start/step (4-D view) and the output shape. */
static fv_status slice_shape(fv_graph *g, fv_node *n, fv_error *err) {
  fv_tensor *x = in_t(g, n, 0), *y = &g->tensors[n->outputs[0]];
  const fv_tensor *starts = const_input(g, n, 1), *ends = const_input(g, n, 2);
  const fv_tensor *axes = n->num_inputs > 3 && in_t(g, n, 3) ? const_input(g, n, 3) : NULL;
  const fv_tensor *steps = n->num_inputs > 4 && in_t(g, n, 4) ? const_input(g, n, 4) : NULL;
  if (!starts || !ends || (n->num_inputs > 3 && in_t(g, n, 3) && !axes) ||
      (n->num_inputs > 4 && in_t(g, n, 4) && !steps))
    return NODE_FAIL(FV_ERR_UNSUPPORTED, "starts, ends, axes and steps must be constant");
  int64_t start[FV_IR_MAX_RANK] = {0}, step[FV_IR_MAX_RANK], d[FV_IR_MAX_RANK];
  for (int i = 0; i < x->rank; i++) step[i] = 1, d[i] = x->dims[i];
  int64_t count = fv_tensor_count(starts);
  if (fv_tensor_count(ends) != count) return NODE_FAIL(FV_ERR_SHAPE, "starts and ends differ in length");
  for (int64_t k = 0; k < count; k++) {
    int axis = norm_axis(axes ? (int)get_int(axes, k) : (int)k, x->rank);
    if (axis < 0 || axis >= x->rank) return NODE_FAIL(FV_ERR_SHAPE, "axis out of range");
    int64_t dim = x->dims[axis], s = get_int(starts, k), e = get_int(ends, k);
    int64_t st = steps ? get_int(steps, k) : 1;
    if (st == 0) return NODE_FAIL(FV_ERR_SHAPE, "step 0");
    if (s < 0) s += dim;
    if (e < 0) e += dim;
    if (st > 0) {
      s = s < 0 ? 0 : s > dim ? dim : s;
      e = e < 0 ? 0 : e > dim ? dim : e;
    } else {  /* ONNX: backwards from start down to end, exclusive */
      s = s < 0 ? 0 : s > dim - 1 ? dim - 1 : s;
      e = e < -1 ? -1 : e > dim - 1 ? dim - 1 : e;
    }
    start[axis] = s, step[axis] = st;
    d[axis] = st > 0 ? (e > s ? (e - s + st - 1) / st : 0) : (s > e ? (s - e - st - 1) / -st : 0);
  }
  set_shape(y, x->rank, d);
  if (x->rank > 4 && !x->data) return NODE_FAIL(FV_ERR_UNSUPPORTED, "slicing a %d-D tensor", x->rank);
  for (int i = 0; i < x->rank && !x->data; i++)
    if (step[i] < 0) return NODE_FAIL(FV_ERR_UNSUPPORTED, "negative steps on activations");
  for (int i = 0; i < 4; i++) {
    int j = i - (4 - x->rank);
    n->attrs.slice_start[i] = j >= 0 ? start[j] : 0;
    n->attrs.slice_step[i] = j >= 0 ? step[j] : 1;
  }
  if (!x->data) return FV_OK;
  fv_status stt = alloc_const(g, n, y, x->dtype, err);
  if (stt) return stt;
  int64_t total = fv_tensor_count(y);
  size_t es = elem_size(x->dtype);
  for (int64_t i = 0; i < total; i++) {
    int64_t rem = i, src = 0, stride = 1;
    for (int k = x->rank - 1; k >= 0; k--) {
      int64_t idx = rem % d[k];
      rem /= d[k];
      src += (start[k] + idx * step[k]) * stride;
      stride *= x->dims[k];
    }
    memcpy((char *)y->data + (size_t)i * es, (char *)x->data + (size_t)src * es, es);
  }
  return FV_OK;
}

static fv_status infer_reshape_like(fv_graph *g, fv_node *n, fv_error *err) {
  fv_tensor *x = in_t(g, n, 0), *y = &g->tensors[n->outputs[0]];
  int64_t d[FV_IR_MAX_RANK];
  int rank = 0;
  int64_t total = fv_tensor_count(x);
  if (n->op == FV_OP_RESHAPE) {
    const fv_tensor *s = const_input(g, n, 1);
    if (!s || s->rank != 1 || s->dims[0] > FV_IR_MAX_RANK)
      return NODE_FAIL(FV_ERR_UNSUPPORTED, "target shape must be a constant of at most %d dims", FV_IR_MAX_RANK);
    rank = (int)s->dims[0];
    int infer = -1;
    int64_t known = 1;
    for (int i = 0; i < rank; i++) {
      d[i] = get_int(s, i);
      if (d[i] == 0 && i < x->rank) d[i] = x->dims[i];
      if (d[i] == -1) {
        if (infer >= 0) return NODE_FAIL(FV_ERR_SHAPE, "two -1 dims");
        infer = i;
      } else if (d[i] < 0) {
        return NODE_FAIL(FV_ERR_SHAPE, "bad target dim %lld", (long long)d[i]);
      } else {
        known *= d[i];
      }
    }
    if (infer >= 0) d[infer] = known ? total / known : 0;
  } else if (n->op == FV_OP_FLATTEN) {
    int axis = norm_axis(n->attrs.axis, x->rank);
    d[0] = 1, d[1] = 1, rank = 2;
    for (int i = 0; i < x->rank; i++) d[i < axis ? 0 : 1] *= x->dims[i];
  } else {  /* Squeeze / Unsqueeze */
    int64_t axes[FV_IR_MAX_RANK];
    int num_axes = n->attrs.num_ints;
    memcpy(axes, n->attrs.ints, sizeof axes);
    const fv_tensor *a = n->num_inputs > 1 ? const_input(g, n, 1) : NULL;
    if (a) {
      num_axes = (int)fv_tensor_count(a);
      if (num_axes > FV_IR_MAX_RANK) return NODE_FAIL(FV_ERR_SHAPE, "too many axes");
      for (int i = 0; i < num_axes; i++) axes[i] = get_int(a, i);
    } else if (n->num_inputs > 1 && in_t(g, n, 1)) {
      return NODE_FAIL(FV_ERR_UNSUPPORTED, "axes must be constant");
    }
    if (n->op == FV_OP_UNSQUEEZE) {
      rank = x->rank + num_axes;
      if (rank > FV_IR_MAX_RANK) return NODE_FAIL(FV_ERR_SHAPE, "rank above %d", FV_IR_MAX_RANK);
      int mark[FV_IR_MAX_RANK] = {0};
      for (int i = 0; i < num_axes; i++) {
        int ax = norm_axis((int)axes[i], rank);
        if (ax < 0 || ax >= rank) return NODE_FAIL(FV_ERR_SHAPE, "axis out of range");
        mark[ax] = 1;
      }
      for (int i = 0, j = 0; i < rank; i++) d[i] = mark[i] ? 1 : x->dims[j++];
    } else {
      int drop[FV_IR_MAX_RANK] = {0};
      for (int i = 0; i < num_axes; i++) {
        int ax = norm_axis((int)axes[i], x->rank);
        if (ax < 0 || ax >= x->rank || x->dims[ax] != 1) return NODE_FAIL(FV_ERR_SHAPE, "bad squeeze axis");
        drop[ax] = 1;
      }
      for (int i = 0; i < x->rank; i++)
        if (num_axes ? !drop[i] : x->dims[i] != 1) d[rank++] = x->dims[i];
    }
  }
  int64_t check = 1;
  for (int i = 0; i < rank; i++) check *= d[i];
  if (check != total) return NODE_FAIL(FV_ERR_SHAPE, "reshape of %lld elements into %lld", (long long)total, (long long)check);
  set_shape(y, rank, d);
  if (!x->data) return FV_OK;
  fv_status st = alloc_const(g, n, y, x->dtype, err);
  if (!st) memcpy(y->data, x->data, (size_t)total * elem_size(x->dtype));
  return st;
}

static fv_status infer_transpose(fv_graph *g, fv_node *n, fv_error *err) {
  fv_tensor *x = in_t(g, n, 0), *y = &g->tensors[n->outputs[0]];
  fv_attrs *at = &n->attrs;
  if (at->num_perm == 0) {
    at->num_perm = x->rank;
    for (int i = 0; i < x->rank; i++) at->perm[i] = x->rank - 1 - i;
  }
  if (at->num_perm != x->rank) return NODE_FAIL(FV_ERR_SHAPE, "perm has %d entries for a %d-D input", at->num_perm, x->rank);
  int64_t d[FV_IR_MAX_RANK];
  int seen = 0;
  for (int i = 0; i < x->rank; i++) {
    if (at->perm[i] < 0 || at->perm[i] >= x->rank || (seen >> at->perm[i] & 1))
      return NODE_FAIL(FV_ERR_SHAPE, "perm is not a permutation");
    seen |= 1 << at->perm[i];
    d[i] = x->dims[at->perm[i]];
  }
  set_shape(y, x->rank, d);
  if (!x->data) return FV_OK;
  fv_status st = alloc_const(g, n, y, x->dtype, err);
  if (st) return st;
  size_t es = elem_size(x->dtype);
  int64_t total = fv_tensor_count(y), xstride[FV_IR_MAX_RANK];
  for (int i = x->rank - 1, stride = 1; i >= 0; i--) xstride[i] = stride, stride *= (int)x->dims[i];
  for (int64_t i = 0; i < total; i++) {
    int64_t rem = i, src = 0;
    for (int k = x->rank - 1; k >= 0; k--) {
      src += (rem % d[k]) * xstride[at->perm[k]];
      rem /= d[k];
    }
    memcpy((char *)y->data + (size_t)i * es, (char *)x->data + (size_t)src * es, es);
  }
  return FV_OK;
}

/* A constant int operand of this node alone, converted to float in place; 0 when
 * another node reads it too (it may read it as integers). */
static int float_copy(fv_graph *g, const fv_node *n, int k) {
  fv_tensor *t = in_t(g, n, k);
  for (int i = 0; i < g->num_nodes; i++)
    for (int j = 0; j < g->nodes[i].num_inputs; j++)
      if (g->nodes[i].inputs[j] == n->inputs[k] && (&g->nodes[i] != n || j != k)) return 0;
  for (int i = 0; i < g->num_outputs; i++)
    if (g->outputs[i] == n->inputs[k]) return 0;
  int64_t count = fv_tensor_count(t);
  for (int64_t i = 0; i < count; i++) ((float *)t->data)[i] = (float)((int64_t *)t->data)[i];  /* 8 bytes to 4, forward */
  t->dtype = FV_DTYPE_FLOAT32;
  return 1;
}

static int all_inputs_const(fv_graph *g, const fv_node *n) {
  for (int k = 0; k < n->num_inputs; k++)
    if (in_t(g, n, k) && !in_t(g, n, k)->data) return 0;
  return 1;
}

static fv_status infer_node(fv_graph *g, fv_node *n, fv_error *err);

/* The shape rules, one per row of ops.def (its infer column): each sets the
 * output's shape, folds constant inputs, and fills the attributes that shape
 * inference derives (pads, scales, Slice starts). */

static fv_status infer_batchnorm(fv_graph *g, fv_node *n, fv_error *err) {
  fv_tensor *x = in_t(g, n, 0), *y = &g->tensors[n->outputs[0]];
  for (int k = 1; k < 5; k++) {
    const fv_tensor *p = const_input(g, n, k);
    if (!p || fv_tensor_count(p) != (x->rank > 1 ? x->dims[1] : 0))
      return NODE_FAIL(FV_ERR_UNSUPPORTED, "scale, bias, mean and var must be constants of one value per channel");
  }
  if (x->rank != 4) return NODE_FAIL(FV_ERR_UNSUPPORTED, "input must be 4-D NCHW");
  set_shape(y, x->rank, x->dims);
  return FV_OK;
}

static fv_status infer_unary(fv_graph *g, fv_node *n, fv_error *err) {
  fv_tensor *x = in_t(g, n, 0), *y = &g->tensors[n->outputs[0]];
  set_shape(y, x->rank, x->dims);
  return all_inputs_const(g, n) ? fold_elementwise(g, n, err) : FV_OK;
}

/* Clip: opset 11 gives min and max as inputs; they become alpha and beta. */
static fv_status infer_clip(fv_graph *g, fv_node *n, fv_error *err) {
  fv_tensor *x = in_t(g, n, 0), *y = &g->tensors[n->outputs[0]];
  if (g->opset >= 11) {
    const fv_tensor *lo = n->num_inputs > 1 && in_t(g, n, 1) ? const_input(g, n, 1) : NULL;
    const fv_tensor *hi = n->num_inputs > 2 && in_t(g, n, 2) ? const_input(g, n, 2) : NULL;
    if ((n->num_inputs > 1 && in_t(g, n, 1) && !lo) || (n->num_inputs > 2 && in_t(g, n, 2) && !hi))
      return NODE_FAIL(FV_ERR_UNSUPPORTED, "min and max must be constant");
    if (lo) n->attrs.alpha = (float)get(lo, 0);
    if (hi) n->attrs.beta = (float)get(hi, 0);
    n->num_inputs = 1;
  }
  set_shape(y, x->rank, x->dims);
  return x->data ? fold_elementwise(g, n, err) : FV_OK;
}

static fv_status infer_binary(fv_graph *g, fv_node *n, fv_error *err) {
  fv_tensor *x = in_t(g, n, 0), *y = &g->tensors[n->outputs[0]];
  if (n->num_inputs == 1 && (n->op == FV_OP_MAX || n->op == FV_OP_MIN)) {
    n->op = FV_OP_IDENTITY;
    return infer_node(g, n, err);
  }
  if (n->num_inputs != 2 || !in_t(g, n, 1))
    return NODE_FAIL(FV_ERR_UNSUPPORTED, "%d inputs (supported: 2)", n->num_inputs);
  fv_status st = broadcast(g, n, x, in_t(g, n, 1), y, err);
  if (st) return st;
  if (all_inputs_const(g, n)) return fold_elementwise(g, n, err);
  for (int k = 0; k < 2; k++)  /* the kernels read float; ONNX allows int operands only as Pow's exponent */
    if (in_t(g, n, k)->dtype != FV_DTYPE_FLOAT32 && (k == 0 || n->op != FV_OP_POW || !float_copy(g, n, k)))
      return NODE_FAIL(FV_ERR_UNSUPPORTED, "integer operand \"%s\" on activations", in_t(g, n, k)->name);
  if (fv_op_traits_of(n->op)->family == FV_KF_FOLD) return NODE_FAIL(FV_ERR_UNSUPPORTED, "only on constants (shape arithmetic)");
  if (y->rank > 4) return NODE_FAIL(FV_ERR_UNSUPPORTED, "%d-D elementwise op", y->rank);
  return FV_OK;
}

/* Pow with a constant exponent on activations is the unary x^alpha. */
static fv_status infer_pow(fv_graph *g, fv_node *n, fv_error *err) {
  fv_tensor *x = in_t(g, n, 0), *y = &g->tensors[n->outputs[0]];
  const fv_tensor *e = const_input(g, n, 1);
  if (!x->data && e && fv_tensor_count(e) == 1) {
    n->attrs.alpha = (float)get(e, 0);
    n->num_inputs = 1;
    set_shape(y, x->rank, x->dims);
    return FV_OK;
  }
  return infer_binary(g, n, err);
}

static fv_status infer_shuffle(fv_graph *g, fv_node *n, fv_error *err) {
  fv_tensor *x = in_t(g, n, 0), *y = &g->tensors[n->outputs[0]];
  int b = n->attrs.block;
  if (x->rank != 4 || b < 1) return NODE_FAIL(FV_ERR_UNSUPPORTED, "input must be 4-D and blocksize >= 1");
  int64_t d[4] = {x->dims[0], x->dims[1], x->dims[2], x->dims[3]};
  if (n->op == FV_OP_SPACE_TO_DEPTH) {
    if (d[2] % b || d[3] % b) return NODE_FAIL(FV_ERR_SHAPE, "size %lldx%lld not a multiple of %d", (long long)d[2], (long long)d[3], b);
    d[1] *= b * b, d[2] /= b, d[3] /= b;
  } else {
    if (d[1] % (b * b)) return NODE_FAIL(FV_ERR_SHAPE, "channels not a multiple of %d", b * b);
    d[1] /= b * b, d[2] *= b, d[3] *= b;
  }
  set_shape(y, 4, d);
  return FV_OK;
}

static fv_status infer_slice(fv_graph *g, fv_node *n, fv_error *err) {
  if (g->opset < 10) return NODE_FAIL(FV_ERR_UNSUPPORTED, "Slice before opset 10");
  return slice_shape(g, n, err);
}

static fv_status infer_pad(fv_graph *g, fv_node *n, fv_error *err) {
  fv_tensor *x = in_t(g, n, 0), *y = &g->tensors[n->outputs[0]];
  const fv_tensor *p = const_input(g, n, 1), *v = n->num_inputs > 2 && in_t(g, n, 2) ? const_input(g, n, 2) : NULL;
  if (!p || fv_tensor_count(p) != 2 * x->rank || x->rank != 4)
    return NODE_FAIL(FV_ERR_UNSUPPORTED, "pads must be a constant of 8 values on a 4-D input");
  if (n->num_inputs > 2 && in_t(g, n, 2) && (!v || fv_tensor_count(v) != 1))
    return NODE_FAIL(FV_ERR_UNSUPPORTED, "constant_value must be a constant of one value");
  int64_t d[4];
  for (int i = 0; i < 4; i++) {
    int64_t b = get_int(p, i), e = get_int(p, 4 + i);
    if (b < 0 || e < 0) return NODE_FAIL(FV_ERR_UNSUPPORTED, "negative pads");
    n->attrs.pad_before[i] = b;
    d[i] = x->dims[i] + b + e;
  }
  n->attrs.pad_value = v ? (float)get(v, 0) : 0.0f;
  set_shape(y, 4, d);
  return FV_OK;
}

static fv_status infer_identity(fv_graph *g, fv_node *n, fv_error *err) {
  fv_tensor *x = in_t(g, n, 0), *y = &g->tensors[n->outputs[0]];
  set_shape(y, x->rank, x->dims);
  if (x->data) {
    fv_status st = alloc_const(g, n, y, x->dtype, err);
    if (!st) memcpy(y->data, x->data, (size_t)fv_tensor_count(x) * elem_size(x->dtype));
    return st;
  }
  return FV_OK;
}

/* opset 12: training_mode, an input; inference only */
static fv_status infer_dropout(fv_graph *g, fv_node *n, fv_error *err) {
  const fv_tensor *tm = n->num_inputs > 2 ? in_t(g, n, 2) : NULL;
  if (tm && (!tm->data || fv_tensor_count(tm) != 1 || get(tm, 0) != 0))
    return NODE_FAIL(FV_ERR_UNSUPPORTED, "training_mode must be a constant false");
  return infer_identity(g, n, err);
}

static fv_status infer_cast(fv_graph *g, fv_node *n, fv_error *err) {
  fv_tensor *x = in_t(g, n, 0), *y = &g->tensors[n->outputs[0]];
  set_shape(y, x->rank, x->dims);
  int to_float = n->attrs.to_dtype == 1 || n->attrs.to_dtype == 10 || n->attrs.to_dtype == 11;
  if (!x->data) {
    if (!to_float) return NODE_FAIL(FV_ERR_UNSUPPORTED, "casting activations to type %lld", (long long)n->attrs.to_dtype);
    return FV_OK;
  }
  fv_status st = alloc_const(g, n, y, to_float ? FV_DTYPE_FLOAT32 : FV_DTYPE_INT64, err);
  for (int64_t i = 0; !st && i < fv_tensor_count(x); i++) {
    if (to_float) ((float *)y->data)[i] = (float)get(x, i);
    else ((int64_t *)y->data)[i] = x->dtype == FV_DTYPE_INT64 ? get_int(x, i) : (int64_t)get(x, i);
  }
  return st;
}

static fv_status infer_shape(fv_graph *g, fv_node *n, fv_error *err) {
  fv_tensor *x = in_t(g, n, 0), *y = &g->tensors[n->outputs[0]];
  int64_t r = x->rank;
  set_shape(y, 1, &r);
  fv_status st = alloc_const(g, n, y, FV_DTYPE_INT64, err);
  if (!st) memcpy(y->data, x->dims, (size_t)r * sizeof(int64_t));
  return st;
}

static fv_status infer_gather(fv_graph *g, fv_node *n, fv_error *err) {
  fv_tensor *x = in_t(g, n, 0), *y = &g->tensors[n->outputs[0]];
  const fv_tensor *ind = const_input(g, n, 1);
  if (!x->data || !ind) return NODE_FAIL(FV_ERR_UNSUPPORTED, "only constant data and indices (shape arithmetic)");
  int axis = norm_axis(n->attrs.axis, x->rank);
  if (axis < 0 || axis >= x->rank || x->rank + ind->rank - 1 > FV_IR_MAX_RANK)
    return NODE_FAIL(FV_ERR_SHAPE, "axis out of range");
  int64_t d[FV_IR_MAX_RANK];
  int rank = 0;
  for (int i = 0; i < axis; i++) d[rank++] = x->dims[i];
  for (int i = 0; i < ind->rank; i++) d[rank++] = ind->dims[i];
  for (int i = axis + 1; i < x->rank; i++) d[rank++] = x->dims[i];
  set_shape(y, rank, d);
  fv_status st = alloc_const(g, n, y, x->dtype, err);
  if (st) return st;
  int64_t outer = 1, inner = 1, ni = fv_tensor_count(ind);
  for (int i = 0; i < axis; i++) outer *= x->dims[i];
  for (int i = axis + 1; i < x->rank; i++) inner *= x->dims[i];
  size_t es = elem_size(x->dtype);
  for (int64_t o = 0; o < outer; o++)
    for (int64_t k = 0; k < ni; k++) {
      int64_t j = get_int(ind, k);
      if (j < 0) j += x->dims[axis];
      if (j < 0 || j >= x->dims[axis]) return NODE_FAIL(FV_ERR_SHAPE, "index %lld out of range", (long long)j);
      memcpy((char *)y->data + (size_t)((o * ni + k) * inner) * es,
             (char *)x->data + (size_t)((o * x->dims[axis] + j) * inner) * es, (size_t)inner * es);
    }
  return FV_OK;
}

static fv_status infer_constant_of_shape(fv_graph *g, fv_node *n, fv_error *err) {
  fv_tensor *x = in_t(g, n, 0), *y = &g->tensors[n->outputs[0]];
  if (!x->data || x->rank != 1 || x->dims[0] > FV_IR_MAX_RANK) return NODE_FAIL(FV_ERR_UNSUPPORTED, "shape must be constant");
  int64_t d[FV_IR_MAX_RANK];
  for (int i = 0; i < x->dims[0]; i++) d[i] = get_int(x, i);
  set_shape(y, (int)x->dims[0], d);
  if (fv_tensor_count(y) > (1 << 24)) return NODE_FAIL(FV_ERR_UNSUPPORTED, "constant too large");
  fv_dtype dt = n->attrs.to_dtype == FV_DTYPE_INT64 ? FV_DTYPE_INT64 : FV_DTYPE_FLOAT32;
  fv_status st = alloc_const(g, n, y, dt, err);
  for (int64_t i = 0; !st && i < fv_tensor_count(y); i++) {
    if (dt == FV_DTYPE_INT64) ((int64_t *)y->data)[i] = (int64_t)n->attrs.pad_value;
    else ((float *)y->data)[i] = n->attrs.pad_value;
  }
  return st;
}

/* Softmax over attrs.axis, made non-negative here; the kernels take up to 4-D. */
static fv_status infer_softmax(fv_graph *g, fv_node *n, fv_error *err) {
  fv_tensor *x = in_t(g, n, 0), *y = &g->tensors[n->outputs[0]];
  int axis = norm_axis(n->attrs.axis, x->rank);
  if (axis < 0 || axis >= x->rank) return NODE_FAIL(FV_ERR_SHAPE, "axis %d out of range", n->attrs.axis);
  if (x->rank > 4) return NODE_FAIL(FV_ERR_UNSUPPORTED, "%d-D input (supported: up to 4-D)", x->rank);
  if (x->data) return NODE_FAIL(FV_ERR_UNSUPPORTED, "a constant input (not folded)");
  n->attrs.axis = axis;
  set_shape(y, x->rank, x->dims);
  return FV_OK;
}

/* KernelApply (kernel_apply.h): x [1,C,H,W] and weights [1,k*k,H,W], both
 * activations; k odd, 1 to FV_KERNEL_APPLY_MAX_K.  The window is kept as a
 * stride-1 kernel with pads (k - 1) / 2, which is what the tiling reads. */
static fv_status infer_kernel_apply(fv_graph *g, fv_node *n, fv_error *err) {
  const fv_tensor *x = in_t(g, n, 0), *w = in_t(g, n, 1);
  fv_attrs *at = &n->attrs;
  const int k = at->kernel[0];
  if (k < 1 || k > FV_KERNEL_APPLY_MAX_K || k % 2 == 0)
    return NODE_FAIL(FV_ERR_UNSUPPORTED, "kernel_size %d (supported: odd, 1 to %d)", k, FV_KERNEL_APPLY_MAX_K);
  if (n->num_inputs != 2 || !w) return NODE_FAIL(FV_ERR_FORMAT, "needs 2 inputs (x, weights), has %d", n->num_inputs);
  if (x->rank != 4 || w->rank != 4) return NODE_FAIL(FV_ERR_UNSUPPORTED, "x and weights must be 4-D NCHW");
  if (x->data || w->data) return NODE_FAIL(FV_ERR_UNSUPPORTED, "a constant input (not folded)");
  if (w->dims[0] != x->dims[0] || w->dims[1] != (int64_t)k * k || w->dims[2] != x->dims[2] || w->dims[3] != x->dims[3])
    return NODE_FAIL(FV_ERR_SHAPE, "weights must be [%lld, %d, %lld, %lld] for kernel_size %d (are [%lld, %lld, %lld, %lld])",
                     (long long)x->dims[0], k * k, (long long)x->dims[2], (long long)x->dims[3], k, (long long)w->dims[0],
                     (long long)w->dims[1], (long long)w->dims[2], (long long)w->dims[3]);
  at->kernel[1] = k;
  at->stride[0] = at->stride[1] = at->dilation[0] = at->dilation[1] = 1;
  for (int i = 0; i < 4; i++) at->pads[i] = (k - 1) / 2;
  set_shape(&g->tensors[n->outputs[0]], 4, x->dims);
  n->macs = x->dims[1] * x->dims[2] * x->dims[3] * k * k;
  return FV_OK;
}

static fv_status infer_none(fv_graph *g, fv_node *n, fv_error *err) {
  return NODE_FAIL(FV_ERR_UNSUPPORTED, "no shape rule");
}

typedef fv_status (*infer_fn)(fv_graph *g, fv_node *n, fv_error *err);

static const infer_fn infer_rules[FV_OP_COUNT] = {
#define FV_OP(id, onnx_name, arity, ew, halo, s8, family, cost, flags, unary, binary, infer) [FV_OP_##id] = infer_##infer,
#include "ops.def"
#undef FV_OP
};

static fv_status infer_node(fv_graph *g, fv_node *n, fv_error *err) {
  for (int k = 0; k < n->num_inputs; k++) {
    fv_tensor *t = in_t(g, n, k);
    if (t && t->rank < 0) return NODE_FAIL(FV_ERR_SHAPE, "input \"%s\" has no shape", t->name);
  }
  if (!in_t(g, n, 0) && n->op != FV_OP_MAX && n->op != FV_OP_MIN)
    return NODE_FAIL(FV_ERR_FORMAT, "first input missing");
  if (fv_op_traits_of(n->op)->flags & FV_OPF_BATCH1) {
    fv_status st = batch_one(g, n, in_t(g, n, 0), err);
    if (st) return st;
  }
  return infer_rules[n->op](g, n, err);
}

/* Resolves "height", "width", "height/K" and other dim_params. */
static fv_status bind_inputs(fv_graph *g, const fv_bind *b, fv_error *err) {
  struct { const char *name; int64_t value; } seen[32];
  int num_seen = 0;
  for (int i = 0; i < g->num_inputs; i++) {
    fv_tensor *t = &g->tensors[g->inputs[i]];
    for (int k = 0; b && k < b->num_shapes; k++) {
      if (strcmp(b->shape_names[k], t->name)) continue;
      /* explicit shapes are given 4-D, right-aligned; keep the model's rank */
      for (int j = 0; j < t->rank; j++) {
        int64_t v = b->shapes[k][4 - t->rank + j];
        if (t->dims[j] > 0 && !t->dim_params[j] && t->dims[j] != v)
          return fv_fail(err, FV_ERR_SHAPE, "%s: input \"%s\": dim %d is %lld, the model needs %lld",
                         g->path, t->name, j, (long long)v, (long long)t->dims[j]);
        t->dims[j] = v;
        if (t->dim_params[j] && num_seen < 32) seen[num_seen].name = t->dim_params[j], seen[num_seen++].value = v;
      }
    }
  }
  for (int i = 0; i < g->num_inputs; i++) {
    fv_tensor *t = &g->tensors[g->inputs[i]];
    if (t->dtype != FV_DTYPE_FLOAT32)
      return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: input \"%s\": an integer input must be given a value "
                     "(fovea run --input makes it a constant); the generated code takes float32 inputs only",
                     g->path, t->name);
    for (int j = 0; j < t->rank; j++) {
      const char *p = t->dim_params[j];
      if (!p || t->dims[j] > 0) continue;
      int64_t base = 0, div = 1;
      char sym[64];
      const char *slash = strchr(p, '/');
      snprintf(sym, sizeof sym, "%.*s", (int)(slash ? (size_t)(slash - p) : strlen(p)), p);
      if (slash) div = atoll(slash + 1);
      if (!strcmp(sym, "height") && b) base = b->height;
      if (!strcmp(sym, "width") && b) base = b->width;
      for (int k = 0; !base && k < num_seen; k++)
        if (!strcmp(seen[k].name, sym)) base = seen[k].value;
      if (j == 0 && !base && t->rank == 4) base = 1, div = 1;  /* batch */
      if (base <= 0 || div <= 0)
        return fv_fail(err, FV_ERR_SHAPE, "%s: input \"%s\": dim %d (\"%s\") is not bound; give a frame size",
                       g->path, t->name, j, p);
      if (base % div)
        return fv_fail(err, FV_ERR_SHAPE, "%s: input \"%s\": dim \"%s\" needs a size that is a multiple of %lld (got %lld)",
                       g->path, t->name, p, (long long)div, (long long)base);
      t->dims[j] = base / div;
    }
  }
  return FV_OK;
}

/* FV_MAX_ELEMS (ir.h): past it, counts and byte sizes are not computed at all. */
static fv_status check_count(const fv_graph *g, const fv_tensor *t, const char *what, fv_error *err) {
  int64_t n;
  for (int i = 0; i < t->rank; i++)
    if (t->dims[i] < 0) return FV_OK;  /* not bound yet: nothing is sized from it */
  if (t->rank < 0 || !fv_tensor_count_checked(t, &n)) return FV_OK;
  char shape[128] = "";
  for (int i = 0, len = 0; i < t->rank && len < (int)sizeof shape; i++)
    len += snprintf(shape + len, sizeof shape - (size_t)len, "%s%lld", i ? "x" : "", (long long)t->dims[i]);
  return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: %s \"%s\" is %s: more than %lld elements", g->path, what,
                 t->name, shape, (long long)FV_MAX_ELEMS);
}

fv_status fv_graph_infer(fv_graph *g, const fv_bind *b, fv_error *err) {
  fv_status st = bind_inputs(g, b, err);
  for (int i = 0; !st && i < g->num_inputs; i++) st = check_count(g, &g->tensors[g->inputs[i]], "input", err);
  for (int i = 0; !st && i < g->num_nodes; i++) {
    fv_node *n = &g->nodes[i];
    if (!n->dead) st = infer_node(g, n, err);
    for (int k = 0; !st && !n->dead && k < n->num_outputs; k++)
      if (n->outputs[k] >= 0) st = check_count(g, &g->tensors[n->outputs[k]], "tensor", err);
    /* a node that folded to constants leaves nothing to run */
    if (!st && g->tensors[n->outputs[0]].data) n->dead = 1;
  }
  return st;
}

static int64_t gcd64(int64_t a, int64_t b) { return b ? gcd64(b, a % b) : a; }

int fv_graph_size_multiple(const fv_graph *g, int64_t multiple[2]) {
  multiple[0] = multiple[1] = 1;
  int any = 0;
  for (int i = 0; i < g->num_inputs; i++) {
    const fv_tensor *t = &g->tensors[g->inputs[i]];
    for (int j = 0; j < t->rank; j++) {
      const char *p = t->dim_params[j];
      if (!p) continue;
      const char *slash = strchr(p, '/');
      size_t len = slash ? (size_t)(slash - p) : strlen(p);
      int axis = len == 6 && !strncmp(p, "height", 6) ? 0 : len == 5 && !strncmp(p, "width", 5) ? 1 : -1;
      if (axis < 0) continue;
      any = 1;
      int64_t k = slash ? atoll(slash + 1) : 1;
      if (k > 1 && k <= (1 << 20)) multiple[axis] = multiple[axis] / gcd64(multiple[axis], k) * k;  /* lcm */
    }
  }
  return any;
}

int fv_tensor_axis_is(const fv_tensor *t, int j, const char *name) {
  return j >= 0 && j < t->rank && t->dim_params[j] && !strcmp(t->dim_params[j], name);
}

fv_status fv_graph_padded_size(const fv_graph *g, const int64_t multiple[2], int64_t *width, int64_t *height,
                               fv_error *err) {
  const int64_t *m = multiple;
  if (*width <= 0 || *height <= 0) return FV_OK;
  if (*height < m[0] || *width < m[1])
    return fv_fail(err, FV_ERR_SHAPE, "%s: size %lldx%lld is below the model's minimum of %lldx%lld", g->path,
                   (long long)*width, (long long)*height, (long long)m[1], (long long)m[0]);
  *height = (*height + m[0] - 1) / m[0] * m[0], *width = (*width + m[1] - 1) / m[1] * m[1];
  return FV_OK;
}
