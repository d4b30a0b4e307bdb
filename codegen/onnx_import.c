/* ONNX -> IR.  protobuf-c decodes the file against onnx.proto; this file maps
 * what it finds onto the operator table and rejects what Fovea cannot run. */
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ir.h"
#include "onnx.pb-c.h"

#define MAX_MODEL_BYTES ((size_t)1 << 31)

static fv_op op_from_onnx(const char *type) {
#define FV_OP(id, onnx_name, ...) if (!strcmp(type, onnx_name)) return FV_OP_##id;
#include "ops.def"
#undef FV_OP
  return FV_OP_COUNT;
}

static void supported_list(char *buf, size_t size) {
  size_t len = 0;
  buf[0] = 0;
  for (int op = 0; op < FV_OP_COUNT && len < size; op++)
    len += (size_t)snprintf(buf + len, size - len, "%s%s", op ? ", " : "", fv_op_name(op));
}

static fv_status read_file(const char *path, unsigned char **data, size_t *size, fv_error *err) {
  FILE *f = fopen(path, "rb");
  if (!f) return fv_fail(err, FV_ERR_IO, "%s: cannot open: %s", path, strerror(errno));
  unsigned char *buf = NULL;
  size_t len = 0, cap = 0;
  for (;;) {
    if (len == cap) {
      cap = cap ? cap * 2 : 1 << 16;
      unsigned char *nb = cap <= MAX_MODEL_BYTES ? realloc(buf, cap) : NULL;
      if (!nb) {
        free(buf);
        fclose(f);
        return fv_fail(err, FV_ERR_NOMEM, "%s: model too large", path);
      }
      buf = nb;
    }
    size_t got = fread(buf + len, 1, cap - len, f);
    len += got;
    if (got == 0) break;
  }
  int bad = ferror(f), e = errno;
  fclose(f);
  if (bad) {
    free(buf);
    return fv_fail(err, FV_ERR_IO, "%s: read failed: %s", path, strerror(e));  /* a directory: EISDIR */
  }
  *data = buf;
  *size = len;
  return FV_OK;
}

/* Element conversion for initializers and Constant values. */
static fv_status tensor_data(const char *path, const char *what, const Onnx__TensorProto *tp,
                             fv_tensor *t, fv_error *err) {
  if (tp->n_dims > FV_IR_MAX_RANK)
    return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: %s: rank %zu (at most %d)", path, what,
                   tp->n_dims, FV_IR_MAX_RANK);
  if (tp->data_location == ONNX__TENSOR_PROTO__DATA_LOCATION__EXTERNAL || tp->n_external_data)
    return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: %s: external tensor data is not supported", path,
                   what);
  size_t count = 1;
  t->rank = (int)tp->n_dims;
  for (size_t i = 0; i < tp->n_dims; i++) {
    if (tp->dims[i] < 0 || tp->dims[i] > (1 << 30) || (tp->dims[i] && count > ((size_t)1 << 31) / (size_t)tp->dims[i]))
      return fv_fail(err, FV_ERR_FORMAT, "%s: %s: bad dimension %lld", path, what,
                     (long long)tp->dims[i]);
    t->dims[i] = tp->dims[i];
    count *= (size_t)tp->dims[i];
  }
  int type = tp->data_type;
  int is_float = type == ONNX__TENSOR_PROTO__DATA_TYPE__FLOAT ||
                 type == ONNX__TENSOR_PROTO__DATA_TYPE__DOUBLE ||
                 type == ONNX__TENSOR_PROTO__DATA_TYPE__FLOAT16;
  int is_int = type == ONNX__TENSOR_PROTO__DATA_TYPE__INT64 ||
               type == ONNX__TENSOR_PROTO__DATA_TYPE__INT32 ||
               type == ONNX__TENSOR_PROTO__DATA_TYPE__BOOL ||
               type == ONNX__TENSOR_PROTO__DATA_TYPE__INT8 ||
               type == ONNX__TENSOR_PROTO__DATA_TYPE__UINT8;
  if (!is_float && !is_int)
    return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: %s: tensor data type %d is not supported", path,
                   what, type);
  size_t elem = type == ONNX__TENSOR_PROTO__DATA_TYPE__DOUBLE || type == ONNX__TENSOR_PROTO__DATA_TYPE__INT64 ? 8
                : type == ONNX__TENSOR_PROTO__DATA_TYPE__FLOAT || type == ONNX__TENSOR_PROTO__DATA_TYPE__INT32 ? 4
                : type == ONNX__TENSOR_PROTO__DATA_TYPE__FLOAT16 ? 2 : 1;
  size_t have = tp->has_raw_data ? tp->raw_data.len / elem
                : type == ONNX__TENSOR_PROTO__DATA_TYPE__FLOAT ? tp->n_float_data
                : type == ONNX__TENSOR_PROTO__DATA_TYPE__DOUBLE ? tp->n_double_data
                : type == ONNX__TENSOR_PROTO__DATA_TYPE__INT64 ? tp->n_int64_data
                : tp->n_int32_data;
  if ((tp->has_raw_data && tp->raw_data.len != count * elem) || have != count)
    return fv_fail(err, FV_ERR_FORMAT, "%s: %s: holds %zu values, its shape needs %zu", path, what,
                   have, count);
  t->dtype = is_float ? FV_DTYPE_FLOAT32 : FV_DTYPE_INT64;
  t->data = malloc((count ? count : 1) * (is_float ? sizeof(float) : sizeof(int64_t)));
  if (!t->data) return fv_fail(err, FV_ERR_NOMEM, "%s: %s: out of memory", path, what);
  const unsigned char *raw = tp->raw_data.data;
  for (size_t i = 0; i < count; i++) {
    double v = 0;
    int64_t iv = 0;
    if (tp->has_raw_data) {
      switch (type) {
      case ONNX__TENSOR_PROTO__DATA_TYPE__FLOAT: { float f; memcpy(&f, raw + 4 * i, 4); v = f; break; }
      case ONNX__TENSOR_PROTO__DATA_TYPE__DOUBLE: memcpy(&v, raw + 8 * i, 8); break;
      case ONNX__TENSOR_PROTO__DATA_TYPE__FLOAT16: {
        uint16_t h; memcpy(&h, raw + 2 * i, 2);
        int e = (h >> 10) & 31, m = h & 1023;
        v = e == 0 ? m * 0x1p-24 : e == 31 ? (m ? NAN : INFINITY) : (1024 + m) * ldexp(1.0, e - 25);
        if (h & 0x8000) v = -v;
        break;
      }
      case ONNX__TENSOR_PROTO__DATA_TYPE__INT64: memcpy(&iv, raw + 8 * i, 8); break;
      case ONNX__TENSOR_PROTO__DATA_TYPE__INT32: { int32_t x; memcpy(&x, raw + 4 * i, 4); iv = x; break; }
      case ONNX__TENSOR_PROTO__DATA_TYPE__INT8: iv = (int8_t)raw[i]; break;
      default: iv = raw[i]; break;
      }
    } else {
      switch (type) {
      case ONNX__TENSOR_PROTO__DATA_TYPE__FLOAT: v = tp->float_data[i]; break;
      case ONNX__TENSOR_PROTO__DATA_TYPE__DOUBLE: v = tp->double_data[i]; break;
      case ONNX__TENSOR_PROTO__DATA_TYPE__INT64: iv = tp->int64_data[i]; break;
      default: iv = tp->int32_data[i]; break;
      }
    }
    if (is_float) ((float *)t->data)[i] = (float)v;
    else ((int64_t *)t->data)[i] = iv;
  }
  return FV_OK;
}

static int intern(fv_graph *g, const char *name) {
  if (!name || !name[0]) return -1;
  int t = fv_graph_find_tensor(g, name);
  return t >= 0 ? t : fv_graph_add_tensor(g, name);
}

/* An int64 attribute value into an int: 0 when it does not fit, so that
 * 2^32 + 1 is refused rather than read as 1. */
static int fits_int(int64_t v, int *dst) {
  if (v < INT_MIN || v > INT_MAX) return 0;
  *dst = (int)v;
  return 1;
}

/* The first max values; -1 when one of them does not fit an int. */
static int attr_ints(const Onnx__AttributeProto *a, int *dst, int max) {
  int n = (int)(a->n_ints < (size_t)max ? a->n_ints : (size_t)max);
  for (int i = 0; i < n; i++)
    if (!fits_int(a->ints[i], &dst[i])) return -1;
  return n;
}

static int str_is(const Onnx__AttributeProto *a, const char *s) {
  return a->s.len == strlen(s) && !memcmp(a->s.data, s, a->s.len);
}

/* Reads the attributes Fovea understands; the rest are rejected by name. */
static fv_status node_attrs(const fv_graph *g, const Onnx__NodeProto *np, fv_node *n, fv_error *err) {
  fv_attrs *at = &n->attrs;
  at->stride[0] = at->stride[1] = at->dilation[0] = at->dilation[1] = at->group = 1;
  at->block = 1;
  at->alpha = n->op == FV_OP_LEAKY_RELU ? 0.01f : n->op == FV_OP_ELU ? 1.0f : 0.0f;
  at->beta = 0.0f;
  at->order = FV_SHUFFLE_DCR;
  at->coord = FV_COORD_HALF_PIXEL;
  at->nearest = FV_NEAREST_ROUND_PREFER_FLOOR;
  at->resize_mode = FV_RESIZE_NEAREST;
  at->count_include_pad = 0;
  at->to_dtype = -1;
  if (n->op == FV_OP_UPSAMPLE) at->coord = FV_COORD_ASYMMETRIC, at->nearest = FV_NEAREST_FLOOR;
  if (n->op == FV_OP_CLIP) at->alpha = -INFINITY, at->beta = INFINITY;
  if (n->op == FV_OP_BATCHNORM) at->alpha = 1e-5f;
  if (n->op == FV_OP_FLATTEN) at->axis = 1;  /* ONNX's default */
  if (n->op == FV_OP_SOFTMAX) at->axis = g->opset >= 13 ? -1 : 1;  /* ONNX's default, by opset */
  int pads[8] = {0}, npads = 0;
  int is_pool = n->op == FV_OP_MAXPOOL || n->op == FV_OP_AVGPOOL;
  for (size_t i = 0; i < np->n_attribute; i++) {
    const Onnx__AttributeProto *a = np->attribute[i];
    const char *k = a->name ? a->name : "";
    int ok = 1;
    /* 1-D pooling: the 2-D window with height 1 (shape inference sees a 3-D input) */
    if (is_pool && a->n_ints == 1 && (!strcmp(k, "kernel_shape") || !strcmp(k, "strides") || !strcmp(k, "dilations"))) {
      int *dst = !strcmp(k, "kernel_shape") ? at->kernel : !strcmp(k, "strides") ? at->stride : at->dilation;
      dst[0] = 1;
      ok = fits_int(a->ints[0], &dst[1]);
      at->pool1d = 1;
    } else if (is_pool && a->n_ints == 2 && !strcmp(k, "pads")) {
      ok = attr_ints(a, pads + 2, 2) == 2;
      pads[0] = 0, pads[1] = pads[2], pads[2] = 0;  /* begin_w, end_w -> 0, begin_w, 0, end_w */
      npads = 4;
      at->pool1d = 1;
    } else if (!strcmp(k, "kernel_shape")) ok = attr_ints(a, at->kernel, 2) == 2 && a->n_ints == 2;
    else if (!strcmp(k, "strides")) ok = attr_ints(a, at->stride, 2) == 2 && a->n_ints == 2;
    else if (!strcmp(k, "dilations")) ok = attr_ints(a, at->dilation, 2) == 2 && a->n_ints == 2;
    else if (!strcmp(k, "pads") && (n->op == FV_OP_CONV || n->op == FV_OP_MAXPOOL || n->op == FV_OP_AVGPOOL))
      ok = (npads = attr_ints(a, pads, 8)) == 4 && a->n_ints == 4;
    else if (!strcmp(k, "group")) ok = fits_int(a->i, &at->group);
    else if (!strcmp(k, "ceil_mode")) ok = fits_int(a->i, &at->ceil_mode);
    else if (!strcmp(k, "count_include_pad")) ok = fits_int(a->i, &at->count_include_pad);
    else if (!strcmp(k, "storage_order")) ok = a->i == 0;
    else if (!strcmp(k, "auto_pad")) {  /* SAME_*: pads from the input size, in shape inference */
      if (str_is(a, "SAME_UPPER")) at->auto_pad = FV_AUTO_PAD_SAME_UPPER;
      else if (str_is(a, "SAME_LOWER")) at->auto_pad = FV_AUTO_PAD_SAME_LOWER;
      else ok = str_is(a, "NOTSET") || str_is(a, "VALID");
    }
    else if (!strcmp(k, "alpha")) at->alpha = a->f;
    else if (!strcmp(k, "beta") && n->op != FV_OP_CLIP) at->beta = a->f;
    else if (!strcmp(k, "epsilon")) at->alpha = a->f;
    else if (!strcmp(k, "momentum") || !strcmp(k, "training_mode") || !strcmp(k, "seed") ||
             !strcmp(k, "ratio")) ok = !(!strcmp(k, "training_mode") && a->i);
    else if (!strcmp(k, "min") && n->op == FV_OP_CLIP) at->alpha = a->f;
    else if (!strcmp(k, "max") && n->op == FV_OP_CLIP) at->beta = a->f;
    else if (!strcmp(k, "axis")) ok = fits_int(a->i, &at->axis);
    else if (!strcmp(k, "kernel_size") && n->op == FV_OP_KERNEL_APPLY)
      ok = fits_int(a->i, &at->kernel[0]);  /* shape inference checks it and sets kernel[1] */
    else if (!strcmp(k, "fmod")) ok = a->i == 0;
    else if (!strcmp(k, "blocksize")) ok = fits_int(a->i, &at->block);
    else if (!strcmp(k, "perm")) ok = (at->num_perm = attr_ints(a, at->perm, FV_IR_MAX_RANK)) >= 0;
    else if (!strcmp(k, "to")) at->to_dtype = a->i;
    else if (!strcmp(k, "axes") || !strcmp(k, "starts") || !strcmp(k, "ends")) {
      /* opset < 10 Slice and opset < 13 Squeeze/Unsqueeze carry these as attributes */
      ok = n->op == FV_OP_SQUEEZE || n->op == FV_OP_UNSQUEEZE;
      at->num_ints = (int)(a->n_ints < FV_IR_MAX_RANK ? a->n_ints : FV_IR_MAX_RANK);
      for (int j = 0; j < at->num_ints; j++) at->ints[j] = a->ints[j];
    } else if (!strcmp(k, "mode") && (n->op == FV_OP_DEPTH_TO_SPACE)) {
      if (str_is(a, "CRD")) at->order = FV_SHUFFLE_CRD;
      else ok = str_is(a, "DCR");
    } else if (!strcmp(k, "mode") && (n->op == FV_OP_RESIZE || n->op == FV_OP_UPSAMPLE)) {
      if (str_is(a, "linear") || str_is(a, "bilinear")) at->resize_mode = FV_RESIZE_LINEAR;
      else ok = str_is(a, "nearest");
    } else if (!strcmp(k, "mode") && n->op == FV_OP_PAD) ok = str_is(a, "constant");
    else if (!strcmp(k, "coordinate_transformation_mode")) {
      if (str_is(a, "half_pixel")) at->coord = FV_COORD_HALF_PIXEL;
      else if (str_is(a, "pytorch_half_pixel")) at->coord = FV_COORD_PYTORCH_HALF_PIXEL;
      else if (str_is(a, "align_corners")) at->coord = FV_COORD_ALIGN_CORNERS;
      else if (str_is(a, "asymmetric")) at->coord = FV_COORD_ASYMMETRIC;
      else if (str_is(a, "tf_half_pixel_for_nn")) at->coord = FV_COORD_TF_HALF_PIXEL_FOR_NN;
      else ok = 0;
    } else if (!strcmp(k, "nearest_mode")) {
      if (str_is(a, "round_prefer_floor")) at->nearest = FV_NEAREST_ROUND_PREFER_FLOOR;
      else if (str_is(a, "round_prefer_ceil")) at->nearest = FV_NEAREST_ROUND_PREFER_CEIL;
      else if (str_is(a, "floor")) at->nearest = FV_NEAREST_FLOOR;
      else if (str_is(a, "ceil")) at->nearest = FV_NEAREST_CEIL;
      else ok = 0;
    } else if (!strcmp(k, "cubic_coeff_a") || !strcmp(k, "exclude_outside") ||
               !strcmp(k, "extrapolation_value")) {
      ok = strcmp(k, "exclude_outside") || a->i == 0;
    } else if (!strcmp(k, "value") && n->op == FV_OP_CONSTANT_OF_SHAPE && a->t) {
      fv_tensor v = {0};
      ok = tensor_data(g->path, n->name, a->t, &v, err) == FV_OK && fv_tensor_count(&v) == 1;
      if (ok) {
        at->to_dtype = v.dtype;
        at->pad_value = v.dtype == FV_DTYPE_FLOAT32 ? *(float *)v.data : (float)*(int64_t *)v.data;
      }
      free(v.data);
    } else ok = 0;
    if (!ok) {
      char val[64] = "";
      if (a->has_s) snprintf(val, sizeof val, " = \"%.*s\"", (int)(a->s.len < 40 ? a->s.len : 40), (const char *)a->s.data);
      else if (a->has_i) snprintf(val, sizeof val, " = %lld", (long long)a->i);
      return fv_fail(err, FV_ERR_UNSUPPORTED,
                     "%s: node \"%s\" (%s): attribute %s%s is not supported", g->path, n->name,
                     fv_op_name(n->op), k, val);
    }
  }
  if (npads == 4) {  /* ONNX: begin_h, begin_w, end_h, end_w */
    at->pads[0] = pads[0], at->pads[1] = pads[1], at->pads[2] = pads[2], at->pads[3] = pads[3];
  }
  return FV_OK;
}

static fv_status add_constant(fv_graph *g, const Onnx__NodeProto *np, fv_error *err) {
  if (np->n_output != 1 || np->n_attribute != 1)
    return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: node \"%s\" (Constant): expects one value", g->path,
                   np->name ? np->name : "");
  int t = intern(g, np->output[0]);
  if (t < 0) return fv_fail(err, FV_ERR_NOMEM, "%s: out of memory", g->path);
  fv_tensor *ct = &g->tensors[t];
  const Onnx__AttributeProto *a = np->attribute[0];
  const char *k = a->name ? a->name : "";  /* optional in the proto: a nameless one is NULL */
  char what[300];
  snprintf(what, sizeof what, "node \"%s\" (Constant)", np->name ? np->name : "");
  /* as for other nodes: a second definition would replace (and leak) the first */
  if (ct->producer >= 0 || ct->data || ct->rank >= 0)
    return fv_fail(err, FV_ERR_FORMAT, "%s: %s: tensor \"%s\" is produced twice", g->path, what, np->output[0]);
  if (!strcmp(k, "value") && a->t) return tensor_data(g->path, what, a->t, ct, err);
  size_t n = !strcmp(k, "value_floats") ? a->n_floats : !strcmp(k, "value_ints") ? a->n_ints : 1;
  int is_float = !strcmp(k, "value_float") || !strcmp(k, "value_floats");
  if (!is_float && strcmp(k, "value_int") && strcmp(k, "value_ints"))
    return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: %s: attribute \"%s\" is not supported", g->path, what, k);
  ct->rank = k[strlen(k) - 1] == 's' ? 1 : 0; /* value_floats, value_ints */
  ct->dims[0] = (int64_t)n;
  ct->dtype = is_float ? FV_DTYPE_FLOAT32 : FV_DTYPE_INT64;
  ct->data = malloc((n ? n : 1) * 8);
  if (!ct->data) return fv_fail(err, FV_ERR_NOMEM, "%s: out of memory", g->path);
  for (size_t i = 0; i < n; i++) {
    if (is_float) ((float *)ct->data)[i] = a->n_floats ? a->floats[i] : a->f;
    else ((int64_t *)ct->data)[i] = a->n_ints ? a->ints[i] : a->i;
  }
  return FV_OK;
}

/* One node of np's operator and attributes on the given inputs and output. */
static fv_status add_node(fv_graph *g, const Onnx__NodeProto *np, fv_op op, const char *node_name,
                          const char *const *inputs, int num_inputs, const char *output, fv_error *err) {
  int n = fv_graph_add_node(g, op, node_name);
  if (n < 0) return fv_fail(err, FV_ERR_NOMEM, "%s: out of memory", g->path);
  fv_node *node = &g->nodes[n];
  fv_status st = node_attrs(g, np, node, err);
  if (st) return st;
  node->num_inputs = num_inputs;
  for (int k = 0; k < num_inputs; k++) {
    int t = intern(g, inputs[k]);
    node = &g->nodes[n];
    node->inputs[k] = t;
    if (t >= 0 && g->tensors[t].producer < 0 && !g->tensors[t].data && g->tensors[t].rank < 0)
      return fv_fail(err, FV_ERR_FORMAT, "%s: node \"%s\": input \"%s\" is not produced before it is used",
                     g->path, node_name, inputs[k]);
  }
  node->num_outputs = 1;
  int t = intern(g, output);
  if (t < 0) return fv_fail(err, FV_ERR_FORMAT, "%s: node \"%s\": output 0 has no name", g->path, node_name);
  node = &g->nodes[n];
  if (g->tensors[t].producer >= 0 || g->tensors[t].data || g->tensors[t].rank >= 0)
    return fv_fail(err, FV_ERR_FORMAT, "%s: node \"%s\": tensor \"%s\" is produced twice", g->path,
                   node_name, output);
  g->tensors[t].producer = n;
  node->outputs[0] = t;
  return FV_OK;
}

/* Max and Min of more than two inputs: a chain of two-input nodes, the last one
 * named as the ONNX node, the intermediates "<output>.fovea_chain<i>". */
static fv_status add_chain(fv_graph *g, const Onnx__NodeProto *np, fv_op op, const char *node_name,
                           fv_error *err) {
  char acc[512], next[512], name[512];
  snprintf(acc, sizeof acc, "%s", np->input[0]);
  for (size_t i = 1; i < np->n_input; i++) {
    int last = i + 1 == np->n_input;
    snprintf(next, sizeof next, "%s.fovea_chain%zu", np->output[0], i);
    snprintf(name, sizeof name, "%s.%zu", node_name, i);
    const char *ins[2] = {acc, np->input[i]};
    fv_status st = add_node(g, np, op, last ? node_name : name, ins, 2, last ? np->output[0] : next, err);
    if (st) return st;
    snprintf(acc, sizeof acc, "%s", next);
  }
  return FV_OK;
}

/* Clip (opset 11) with min or max given as a graph input: not a constant, so not the
 * unary Clip of the kernels. */
static int clip_bound_is_input(const fv_graph *g, const Onnx__NodeProto *np) {
  for (size_t k = 1; k < np->n_input && k < 3; k++) {
    int t = np->input[k] && np->input[k][0] ? fv_graph_find_tensor(g, np->input[k]) : -1;
    for (int i = 0; t >= 0 && i < g->num_inputs; i++)
      if (g->inputs[i] == t && g->tensors[t].dtype == FV_DTYPE_FLOAT32) return 1;
  }
  return 0;
}

/* ...as ONNX defines it: min(max(x, lo), hi), a Max and a Min node, broadcasting
 * the bounds; the intermediate is "<output>.fovea_clip_lo". */
static fv_status add_clip_chain(fv_graph *g, const Onnx__NodeProto *np, const char *node_name, fv_error *err) {
  int has_lo = np->n_input > 1 && np->input[1][0], has_hi = np->n_input > 2 && np->input[2][0];
  char mid[512], name[512];
  snprintf(mid, sizeof mid, "%s.fovea_clip_lo", np->output[0]);
  snprintf(name, sizeof name, "%s.lo", node_name);
  const char *lo_ins[2] = {np->input[0], has_lo ? np->input[1] : ""};
  if (has_lo) {
    fv_status st = add_node(g, np, FV_OP_MAX, has_hi ? name : node_name, lo_ins, 2, has_hi ? mid : np->output[0], err);
    if (st || !has_hi) return st;
  }
  const char *hi_ins[2] = {has_lo ? mid : np->input[0], np->input[2]};
  return add_node(g, np, FV_OP_MIN, node_name, hi_ins, 2, np->output[0], err);
}

/* Graph input i: its element type and its shape, symbolic dims kept by name. */
static fv_status import_input(fv_graph *g, const Onnx__ValueInfoProto *vi, size_t i, fv_error *err) {
  int t = intern(g, vi->name);
  if (t < 0) return fv_fail(err, FV_ERR_FORMAT, "%s: input %zu has no name", g->path, i);
  fv_tensor *it = &g->tensors[t];
  if (it->data) return FV_OK; /* initializers listed as inputs by old exporters */
  if (it->rank >= 0)  /* a second listing would leak the first's dim names and count the input twice */
    return fv_fail(err, FV_ERR_FORMAT, "%s: input \"%s\" is listed twice", g->path, vi->name);
  const Onnx__TypeProto *tp = vi->type;
  int elem = tp && tp->value_case == ONNX__TYPE_PROTO__VALUE_TENSOR_TYPE && tp->tensor_type
             ? tp->tensor_type->elem_type : -1;
  /* int64/int32 inputs (shapes, axes, pads, indices) must be given values that
   * make them constants: fovea run binds them (fv_graph_set_input_value) */
  if (elem == ONNX__TENSOR_PROTO__DATA_TYPE__INT64 || elem == ONNX__TENSOR_PROTO__DATA_TYPE__INT32)
    it->dtype = FV_DTYPE_INT64;
  else if (elem != ONNX__TENSOR_PROTO__DATA_TYPE__FLOAT)
    return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: input \"%s\": only float32 tensors are supported",
                   g->path, vi->name);
  const Onnx__TensorShapeProto *sp = tp->tensor_type->shape;
  if (!sp || sp->n_dim > 4)
    return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: input \"%s\": needs a shape of rank 0 to 4",
                   g->path, vi->name);
  it->rank = (int)sp->n_dim;
  for (size_t d = 0; d < sp->n_dim; d++) {
    const Onnx__TensorShapeProto__Dimension *dim = sp->dim[d];
    if (dim->value_case == ONNX__TENSOR_SHAPE_PROTO__DIMENSION__VALUE_DIM_VALUE && dim->dim_value > FV_MAX_DIM) {
      return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: input \"%s\": dim %zu is %lld (at most %lld)", g->path, vi->name, d,
                     (long long)dim->dim_value, (long long)FV_MAX_DIM);
    } else if (dim->value_case == ONNX__TENSOR_SHAPE_PROTO__DIMENSION__VALUE_DIM_VALUE && dim->dim_value > 0) {
      it->dims[d] = dim->dim_value;
    } else {
      it->dims[d] = -1;
      it->dim_params[d] = strdup(dim->value_case == ONNX__TENSOR_SHAPE_PROTO__DIMENSION__VALUE_DIM_PARAM && dim->dim_param ? dim->dim_param : "?");
      if (!it->dim_params[d]) return fv_fail(err, FV_ERR_NOMEM, "%s: out of memory", g->path);
    }
  }
  g->inputs[g->num_inputs++] = t;
  return FV_OK;
}

/* Node i: its operator from the table (ops.def), then one IR node, or a chain
 * of them (Clip with bound inputs, Max/Min of more than two). */
static fv_status import_node(fv_graph *g, const Onnx__NodeProto *np, size_t i, fv_error *err) {
  const char *type = np->op_type ? np->op_type : "";
  const char *domain = np->domain ? np->domain : "";
  char name[64];
  snprintf(name, sizeof name, "%s_%zu", type, i);
  const char *node_name = np->name && np->name[0] ? np->name : name;
  /* the default domain by op_type; Fovea's own (ai.fovea) by its qualified name in ops.def */
  char qualified[128];
  snprintf(qualified, sizeof qualified, "ai.fovea.%s", type);
  fv_op op = !strcmp(domain, "ai.fovea")              ? op_from_onnx(qualified)
             : domain[0] && strcmp(domain, "ai.onnx") ? FV_OP_COUNT
                                                      : op_from_onnx(type);
  if (op != FV_OP_COUNT && (!strncmp(fv_op_name(op), "ai.fovea.", 9)) != !strcmp(domain, "ai.fovea"))
    op = FV_OP_COUNT;  /* a Fovea operator outside its domain, or a standard one inside it */
  if (op == FV_OP_COUNT) {
    char list[1024];
    supported_list(list, sizeof list);
    return fv_fail(err, FV_ERR_UNSUPPORTED,
                   "%s: node \"%s\": operator %s%s%s is not supported (supported: %s)", g->path,
                   node_name, domain, domain[0] ? "." : "", type, list);
  }
  if (op == FV_OP_CONSTANT) return add_constant(g, np, err);
  if (np->n_input > FV_NODE_MAX_INPUTS || np->n_output > FV_NODE_MAX_OUTPUTS || np->n_output < 1)
    return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: node \"%s\" (%s): %zu inputs and %zu outputs are not supported",
                   g->path, node_name, type, np->n_input, np->n_output);
  /* every operator but Dropout (its mask is never used by inference graphs) has one
   * output: a second one (MaxPool's Indices) would be left unwritten */
  if (op != FV_OP_DROPOUT)
    for (size_t k = 1; k < np->n_output; k++)
      if (np->output[k] && np->output[k][0])
        return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: node \"%s\" (%s): output %zu (\"%s\") is not supported",
                       g->path, node_name, type, k, np->output[k]);
  if (op == FV_OP_CLIP && clip_bound_is_input(g, np)) return add_clip_chain(g, np, node_name, err);
  if ((op == FV_OP_MAX || op == FV_OP_MIN) && np->n_input > 2) return add_chain(g, np, op, node_name, err);
  return add_node(g, np, op, node_name, (const char *const *)np->input, (int)np->n_input, np->output[0], err);
}

static fv_status import_graph(fv_graph *g, const Onnx__ModelProto *m, fv_error *err) {
  const Onnx__GraphProto *gp = m->graph;
  if (!gp) return fv_fail(err, FV_ERR_FORMAT, "%s: not an ONNX model (no graph)", g->path);
  g->opset = 0;
  for (size_t i = 0; i < m->n_opset_import; i++) {
    const char *d = m->opset_import[i]->domain;
    if (!d || !d[0] || !strcmp(d, "ai.onnx")) g->opset = m->opset_import[i]->version;
  }
  if (g->opset < 7 || g->opset > 18)
    return fv_fail(err, FV_ERR_UNSUPPORTED, "%s: opset %lld is not supported (7 to 18)", g->path,
                   (long long)g->opset);
  for (size_t i = 0; i < m->n_metadata_props; i++) {
    fv_kv *kv = realloc(g->meta, (size_t)(g->num_meta + 1) * sizeof *kv);
    if (!kv) return fv_fail(err, FV_ERR_NOMEM, "%s: out of memory", g->path);
    g->meta = kv;
    kv[g->num_meta].key = strdup(m->metadata_props[i]->key ? m->metadata_props[i]->key : "");
    kv[g->num_meta].value = strdup(m->metadata_props[i]->value ? m->metadata_props[i]->value : "");
    if (!kv[g->num_meta].key || !kv[g->num_meta].value) return fv_fail(err, FV_ERR_NOMEM, "%s: out of memory", g->path);
    g->num_meta++;
  }
  for (size_t i = 0; i < gp->n_initializer; i++) {
    const Onnx__TensorProto *tp = gp->initializer[i];
    int t = intern(g, tp->name);
    if (t < 0) return fv_fail(err, FV_ERR_FORMAT, "%s: initializer %zu has no name", g->path, i);
    char what[300];
    snprintf(what, sizeof what, "initializer \"%s\"", tp->name);
    if (g->tensors[t].data)  /* names are unique in ONNX; a second one would replace (and leak) the first */
      return fv_fail(err, FV_ERR_FORMAT, "%s: %s is given twice", g->path, what);
    fv_status st = tensor_data(g->path, what, tp, &g->tensors[t], err);
    if (st) return st;
  }
  g->inputs = calloc(gp->n_input + 1, sizeof *g->inputs);
  g->outputs = calloc(gp->n_output + 1, sizeof *g->outputs);
  if (!g->inputs || !g->outputs) return fv_fail(err, FV_ERR_NOMEM, "%s: out of memory", g->path);
  for (size_t i = 0; i < gp->n_input; i++) {
    fv_status st = import_input(g, gp->input[i], i, err);
    if (st) return st;
  }
  for (size_t i = 0; i < gp->n_node; i++) {
    fv_status st = import_node(g, gp->node[i], i, err);
    if (st) return st;
  }
  for (size_t i = 0; i < gp->n_output; i++) {
    int t = fv_graph_find_tensor(g, gp->output[i]->name ? gp->output[i]->name : "");
    if (t < 0 || (g->tensors[t].producer < 0 && !g->tensors[t].data && g->tensors[t].rank < 0))
      return fv_fail(err, FV_ERR_FORMAT, "%s: output \"%s\" is not produced by any node", g->path,
                     gp->output[i]->name ? gp->output[i]->name : "");
    g->outputs[g->num_outputs++] = t;
  }
  if (g->num_inputs == 0 || g->num_outputs == 0)
    return fv_fail(err, FV_ERR_FORMAT, "%s: model has no inputs or no outputs", g->path);
  return FV_OK;
}

/* Recurrent state pairs: metadata "fovea.state" = "in:out,...", else the naming
 * rule state_in.K <-> state_out.K. */
static fv_status pair_states(fv_graph *g, fv_error *err) {
  const char *decl = fv_graph_meta(g, "fovea.state");
  g->states = calloc((size_t)g->num_inputs + 1, sizeof *g->states);
  if (!g->states) return fv_fail(err, FV_ERR_NOMEM, "%s: out of memory", g->path);
  if (decl) {
    char buf[4096];
    snprintf(buf, sizeof buf, "%s", decl);
    for (char *save = NULL, *tok = strtok_r(buf, ", ", &save); tok; tok = strtok_r(NULL, ", ", &save)) {
      char *colon = strchr(tok, ':');
      if (!colon) return fv_fail(err, FV_ERR_FORMAT, "%s: metadata fovea.state: \"%s\" is not in:out", g->path, tok);
      *colon = 0;
      int in = fv_graph_find_tensor(g, tok), out = fv_graph_find_tensor(g, colon + 1);
      int in_ok = 0;
      for (int i = 0; i < g->num_inputs; i++) in_ok |= g->inputs[i] == in;
      if (in < 0 || out < 0 || !in_ok || !fv_graph_is_output(g, out))
        return fv_fail(err, FV_ERR_FORMAT, "%s: metadata fovea.state: \"%s:%s\" does not name an input and an output",
                       g->path, tok, colon + 1);
      if (g->num_states >= g->num_inputs) return fv_fail(err, FV_ERR_FORMAT, "%s: metadata fovea.state: too many pairs", g->path);
      g->states[g->num_states++] = (fv_state_pair){in, out};
    }
    return FV_OK;
  }
  for (int i = 0; i < g->num_inputs; i++) {
    const char *name = g->tensors[g->inputs[i]].name;
    if (strncmp(name, "state_in.", 9)) continue;
    char out_name[1024];
    snprintf(out_name, sizeof out_name, "state_out.%s", name + 9);
    int out = fv_graph_find_tensor(g, out_name);
    if (out < 0 || !fv_graph_is_output(g, out))
      return fv_fail(err, FV_ERR_FORMAT, "%s: state input \"%s\" has no output \"%s\"", g->path, name, out_name);
    g->states[g->num_states++] = (fv_state_pair){g->inputs[i], out};
  }
  return FV_OK;
}

fv_status fv_onnx_load(const char *path, fv_graph *g, fv_error *err) {
  memset(g, 0, sizeof *g);
  g->path = strdup(path);
  if (!g->path) return fv_fail(err, FV_ERR_NOMEM, "%s: out of memory", path);
  unsigned char *data = NULL;
  size_t size = 0;
  fv_status st = read_file(path, &data, &size, err);
  if (st) {
    fv_graph_free(g);
    return st;
  }
  Onnx__ModelProto *m = size ? onnx__model_proto__unpack(NULL, size, data) : NULL;
  free(data);
  if (!m) {
    fv_graph_free(g);
    return fv_fail(err, FV_ERR_FORMAT, "%s: not a valid ONNX file (protobuf decoding failed: truncated or not ONNX)", path);
  }
  st = import_graph(g, m, err);
  onnx__model_proto__free_unpacked(m, NULL);
  if (!st) st = pair_states(g, err);
  if (st) fv_graph_free(g);
  return st;
}
