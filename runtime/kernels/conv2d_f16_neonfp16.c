#include "conv2d_s8.h"
fv_conv2d_f16_run_fn fv_conv2d_f16_neonfp16_kernel(void) { return NULL; }
