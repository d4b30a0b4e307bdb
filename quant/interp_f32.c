#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "interp.h"
#include "../codegen/shape.h"

static int keeps_buffer(const fv_graph *g, int t) {
  for (int i = 0; i < g->num_inputs; i++)
    if (g->inputs[i] == t) return 1;
  return fv_graph_is_output(g, t);
}

fv_status fv_interp_init(fv_interp *in, const fv_graph *g, fv_precision p, fv_error *err) {
  memset(in, 0, sizeof *in);
  in->g = g;
  in->precision = p;
  in->bufs = calloc((size_t)g->num_tensors, sizeof *in->bufs);
  in->last_use = malloc((size_t)g->num_tensors * sizeof *in->last_use);
  if (!in->bufs || !in->last_use) {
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
    const fv_tensor *t = &g->tensors[g->inputs[i]];
    in->bufs[g->inputs[i]] = calloc((size_t)fv_tensor_count(t) + 1, sizeof(float));
    if (!in->bufs[g->inputs[i]]) {
      fv_interp_free(in);
      return fv_fail(err, FV_ERR_NOMEM, "%s: input \"%s\": out of memory", g->path, t->name);
    }
  }
  return FV_OK;
}

float *fv_interp_buffer(fv_interp *in, int tensor) {
  const fv_tensor *t = &in->g->tensors[tensor];
  return t->data ? (float *)t->data : in->bufs[tensor];
}

static void conv_params(const fv_graph *g, const fv_node *n, fv_conv2d_params *p) {
  const fv_tensor *x = &g->tensors[n->inputs[0]], *y = &g->tensors[n->outputs[0]];
  *p = (fv_conv2d_params){
      .in_c = (int)x->dims[1], .in_h = (int)x->dims[2], .in_w = (int)x->dims[3],
      .out_c = (int)y->dims[1], .out_h = (int)y->dims[2], .out_w = (int)y->dims[3],
      .k_h = n->attrs.kernel[0], .k_w = n->attrs.kernel[1],
      .stride_h = n->attrs.stride[0], .stride_w = n->attrs.stride[1],
      .pad_top = n->attrs.pads[0], .pad_left = n->attrs.pads[1],
      .dil_h = n->attrs.dilation[0], .dil_w = n->attrs.dilation[1], .act = n->act};
}

static fv_binary_op binary_op(fv_op op) {
  switch (op) {
  case FV_OP_SUB: return FV_BINARY_SUB;
  case FV_OP_MUL: return FV_BINARY_MUL;
  case FV_OP_DIV: return FV_BINARY_DIV;
  case FV_OP_MAX: return FV_BINARY_MAX;
  case FV_OP_MIN: return FV_BINARY_MIN;
  case FV_OP_POW: return FV_BINARY_POW;
  default: return FV_BINARY_ADD;
  }
}

static void run_binary(fv_interp *in, const fv_node *n, const float *x, const int64_t xd[4], float *y,
                       const int64_t yd[4]) {
  int64_t bd[4];
  fv_tensor_dims4(&in->g->tensors[n->inputs[1]], bd);
  fv_binary_f32_ref(binary_op(n->op), x, xd, fv_interp_buffer(in, n->inputs[1]), bd, y, yd);
}

static void run_node(fv_interp *in, const fv_node *n, float *y) {
  const fv_graph *g = in->g;
  const fv_tensor *xt = &g->tensors[n->inputs[0]], *yt = &g->tensors[n->outputs[0]];
  const float *x = fv_interp_buffer(in, n->inputs[0]);
  int64_t xd[4], yd[4];
  fv_tensor_dims4(xt, xd);
  fv_tensor_dims4(yt, yd);
  switch (n->op) {
  case FV_OP_CONV: {
    fv_conv2d_params p;
    conv_params(g, n, &p);
    const float *bias = n->num_inputs > 2 && n->inputs[2] >= 0 ? fv_interp_buffer(in, n->inputs[2]) : NULL;
    if (in->precision == FV_PRECISION_FP32_ACC64) fv_conv2d_f32_acc64_ref(&p, x, fv_interp_buffer(in, n->inputs[1]), bias, y);
    else fv_conv2d_f32_ref(&p, x, fv_interp_buffer(in, n->inputs[1]), bias, y);
    break;
  }
  case FV_OP_BATCHNORM: {
    const float *scale = fv_interp_buffer(in, n->inputs[1]), *shift = fv_interp_buffer(in, n->inputs[2]);
    const float *mean = fv_interp_buffer(in, n->inputs[3]), *var = fv_interp_buffer(in, n->inputs[4]);
    size_t plane = (size_t)(xd[2] * xd[3]);
    for (int64_t c = 0; c < xd[1]; c++) {
      float k = scale[c] / sqrtf(var[c] + n->attrs.alpha);
      for (size_t i = 0; i < plane; i++) y[c * plane + i] = (x[c * plane + i] - mean[c]) * k + shift[c];
    }
    break;
  }
  case FV_OP_MAXPOOL:
  case FV_OP_AVGPOOL: {
    fv_pool2d_params p = {n->op == FV_OP_MAXPOOL ? FV_POOL_MAX : FV_POOL_AVG, (int)xd[1], (int)xd[2], (int)xd[3],
                          (int)yd[2], (int)yd[3], n->attrs.kernel[0], n->attrs.kernel[1], n->attrs.stride[0],
                          n->attrs.stride[1], n->attrs.pads[0], n->attrs.pads[1], n->attrs.count_include_pad};
    fv_pool2d_f32_ref(&p, x, y);
    break;
  }
  case FV_OP_RESIZE:
  case FV_OP_UPSAMPLE: {
    fv_resize_params p = {n->attrs.resize_mode, n->attrs.coord, n->attrs.nearest, (int)xd[1], (int)xd[2], (int)xd[3],
                          (int)yd[2], (int)yd[3], n->attrs.scale_h, n->attrs.scale_w};
    fv_resize_f32_ref(&p, x, y);
    break;
  }
  case FV_OP_CONCAT: {
    int64_t off = 0;
    int axis = n->attrs.axis + (4 - yt->rank);
    for (int k = 0; k < n->num_inputs; k++) {
      int64_t d[4];
      fv_tensor_dims4(&g->tensors[n->inputs[k]], d);
      fv_concat_part_ref(fv_interp_buffer(in, n->inputs[k]), d, axis, off, y, yd, sizeof *y);
      off += d[axis];
    }
    break;
  }
  case FV_OP_SPACE_TO_DEPTH:
    fv_space_to_depth_ref(n->attrs.order, n->attrs.block, (int)xd[1], (int)xd[2], (int)xd[3], sizeof *y, x, y);
    break;
  case FV_OP_DEPTH_TO_SPACE:
    fv_depth_to_space_ref(n->attrs.order, n->attrs.block, (int)xd[1], (int)xd[2], (int)xd[3], sizeof *y, x, y);
    break;
  case FV_OP_SLICE: fv_slice_ref(x, xd, n->attrs.slice_start, n->attrs.slice_step, y, yd, sizeof *y); break;
  case FV_OP_PAD: fv_pad_ref(x, xd, n->attrs.pad_before, &n->attrs.pad_value, y, yd, sizeof *y); break;
  case FV_OP_IDENTITY: memcpy(y, x, (size_t)fv_tensor_count(yt) * sizeof *y); break;
  case FV_OP_ADD: case FV_OP_SUB: case FV_OP_MUL: case FV_OP_DIV: case FV_OP_MAX: case FV_OP_MIN:
    run_binary(in, n, x, xd, y, yd);
    break;
  case FV_OP_FLOOR:
    for (int64_t i = 0; i < fv_tensor_count(yt); i++) y[i] = floorf(x[i]);
    break;
  default:
    if (n->op == FV_OP_POW && n->num_inputs == 2) run_binary(in, n, x, xd, y, yd);  /* tensor exponent */
    else fv_unary_f32_ref(fv_node_activation(n), x, y, (size_t)fv_tensor_count(yt));
    break;
  }
}

fv_status fv_interp_run(fv_interp *in, fv_error *err) {
  const fv_graph *g = in->g;
  for (int i = 0; i < g->num_nodes; i++) {
    const fv_node *n = &g->nodes[i];
    if (n->dead) continue;
    int t = n->outputs[0];
    if (!in->bufs[t]) {
      in->bufs[t] = malloc(((size_t)fv_tensor_count(&g->tensors[t]) + 1) * sizeof(float));
      if (!in->bufs[t])
        return fv_fail(err, FV_ERR_NOMEM, "%s: node \"%s\": out of memory", g->path, n->name);
    }
    run_node(in, n, in->bufs[t]);
    if (in->hook) in->hook(in->hook_user, g, i, t, in->bufs[t]);
    for (int k = 0; k < n->num_inputs; k++) {
      int u = n->inputs[k];
      if (u >= 0 && in->last_use[u] == i && in->bufs[u]) {
        free(in->bufs[u]);
        in->bufs[u] = NULL;
      }
    }
  }
  return FV_OK;
}

void fv_interp_free(fv_interp *in) {
  if (in->bufs)
    for (int t = 0; t < in->g->num_tensors; t++) free(in->bufs[t]);
  free(in->bufs);
  free(in->last_use);
  memset(in, 0, sizeof *in);
}
