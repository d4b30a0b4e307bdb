#include "conv2d_s8.h"
fv_conv2d_f32_run_fn fv_conv2d_f32_avx512_kernel(void) { return NULL; }
