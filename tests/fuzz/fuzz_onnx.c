/* libFuzzer: ONNX import (fv_onnx_load), then shape inference, folding and the
 * graph passes (fv_graph_prepare) at a small frame size, then — when the
 * prepared graph is small — one fp32 run of the reference interpreter, so the
 * kernels meet fuzzed shapes and attributes too.
 *   build/fuzz/fuzz_onnx build/fuzz/corpus/onnx -dict=build/fuzz/onnx.dict */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "../../codegen/ir.h"
#include "../../quant/interp.h"
#include "fuzz_common.h"

/* Elements over all tensors above which the interpreter is not run (time and
 * memory per input stay bounded; the import and passes always run). */
#define MAX_RUN_ELEMS (1 << 18)

static int small_enough(const fv_graph *g) {
  int64_t total = 0;
  for (int t = 0; t < g->num_tensors; t++) {
    const fv_tensor *ts = &g->tensors[t];
    if (ts->rank < 0) continue;
    int64_t n = 1;
    for (int i = 0; i < ts->rank; i++) {
      if (ts->dims[i] < 0 || ts->dims[i] > MAX_RUN_ELEMS) return 0;
      n *= ts->dims[i];
      if (n > MAX_RUN_ELEMS) return 0;
    }
    total += n;
    if (total > MAX_RUN_ELEMS) return 0;
  }
  return 1;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  const char *path = fuzz_file(data, size);
  fv_graph g;
  fv_error err = {0};
  if (fv_onnx_load(path, &g, &err) != FV_OK) {
    fuzz_check_message(&err, path);
    return 0;
  }
  fv_bind bind = {.height = 16, .width = 16};
  if (fv_graph_prepare(&g, &bind, &err) != FV_OK) {
    fuzz_check_message(&err, path);
    fv_graph_free(&g);
    return 0;
  }
  if (small_enough(&g)) {
    fv_interp in;
    if (fv_interp_init(&in, &g, FV_PRECISION_FP32, &err) == FV_OK) {
      /* inputs: a ramp with a negative value, a zero and a large one */
      for (int i = 0; i < g.num_inputs; i++) {
        float *buf = fv_interp_buffer(&in, g.inputs[i]);
        int64_t n = fv_tensor_count(&g.tensors[g.inputs[i]]);
        for (int64_t k = 0; buf && k < n; k++) buf[k] = (float)(k % 7) * 0.25f - 0.5f + (k == 3 ? 100.0f : 0.0f);
      }
      if (fv_interp_run(&in, &err) != FV_OK) fuzz_check_message(&err, NULL);
      fv_interp_free(&in);
    } else {
      fuzz_check_message(&err, NULL);
    }
  }
  fv_graph_free(&g);
  return 0;
}
