#include "node_params.h"

#include "lower_s8.h"

void fv_node_conv_params(const fv_graph *g, const fv_node *n, fv_conv2d_params *p) {
  const fv_tensor *x = &g->tensors[n->inputs[0]], *y = &g->tensors[n->outputs[0]];
  *p = (fv_conv2d_params){
      .in_c = (int)x->dims[1], .in_h = (int)x->dims[2], .in_w = (int)x->dims[3],
      .out_c = (int)y->dims[1], .out_h = (int)y->dims[2], .out_w = (int)y->dims[3],
      .k_h = n->attrs.kernel[0], .k_w = n->attrs.kernel[1],
      .stride_h = n->attrs.stride[0], .stride_w = n->attrs.stride[1],
      .pad_top = n->attrs.pads[0], .pad_left = n->attrs.pads[1],
      .dil_h = n->attrs.dilation[0], .dil_w = n->attrs.dilation[1], .act = n->act};
}

void fv_node_conv_s8_params(const fv_graph *g, const fv_node *n, fv_conv2d_s8_params *p) {
  const fv_s8_node *s = n->s8;
  *p = (fv_conv2d_s8_params){.in_zp = g->tensors[n->inputs[0]].q.zero_point, .out_zp = g->tensors[n->outputs[0]].q.zero_point,
                             .out_min = s->out_min, .out_max = s->out_max, .bias = s->bias, .rq_pos = s->rq_pos,
                             .rq_neg = s->rq_neg};
  fv_node_conv_params(g, n, &p->geom);
}

void fv_node_pool_params(const fv_node *n, const int64_t xd[4], const int64_t yd[4], fv_pool2d_params *p) {
  *p = (fv_pool2d_params){n->op == FV_OP_MAXPOOL ? FV_POOL_MAX : FV_POOL_AVG, (int)xd[1], (int)xd[2], (int)xd[3],
                          (int)yd[2], (int)yd[3], n->attrs.kernel[0], n->attrs.kernel[1], n->attrs.stride[0],
                          n->attrs.stride[1], n->attrs.pads[0], n->attrs.pads[1], n->attrs.count_include_pad};
}

void fv_node_resize_params(const fv_node *n, const int64_t xd[4], const int64_t yd[4], fv_resize_params *p) {
  *p = (fv_resize_params){n->attrs.resize_mode, n->attrs.coord, n->attrs.nearest, (int)xd[1], (int)xd[2], (int)xd[3],
                          (int)yd[2], (int)yd[3], n->attrs.scale_h, n->attrs.scale_w};
}

int fv_resize_is_2x(const fv_resize_params *p) {
  if (p->mode != FV_RESIZE_NEAREST || p->out_h != 2 * p->in_h || p->out_w != 2 * p->in_w) return 0;
  for (int i = 0; i < p->out_h; i++)
    if (fv_resize_nearest_source(p, i, p->in_h, p->out_h, p->scale_h) != i / 2) return 0;
  for (int i = 0; i < p->out_w; i++)
    if (fv_resize_nearest_source(p, i, p->in_w, p->out_w, p->scale_w) != i / 2) return 0;
  return 1;
}

void fv_node_softmax_bounds(const fv_graph *g, const fv_node *n, int64_t *outer, int64_t *len, int64_t *inner) {
  const fv_tensor *x = &g->tensors[n->inputs[0]];
  const int axis = n->attrs.axis;
  *outer = *len = *inner = 1;
  for (int i = 0; i < x->rank; i++) {
    if (i < axis) *outer *= x->dims[i];
    else if (i == axis || g->opset < 13) *len *= x->dims[i];
    else *inner *= x->dims[i];
  }
}

void fv_node_kernel_apply_params(const fv_graph *g, const fv_node *n, fv_kernel_apply_params *p) {
  int64_t xd[4];
  fv_tensor_dims4(&g->tensors[n->inputs[0]], xd);
  *p = (fv_kernel_apply_params){(int)xd[1], n->attrs.kernel[0], (int)xd[2], (int)xd[3]};
}
