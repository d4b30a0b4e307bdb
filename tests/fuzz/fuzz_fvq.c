/* libFuzzer: .fvq quantization files (fv_fvq_read) applied to a prepared zoo
 * model, then what a good file leads to: precision assignment, int8 lowering
 * (scales, zero points, requantization multipliers from the fuzzed ranges)
 * and one run of the integer reference on extreme inputs (NaN, +-Inf, huge,
 * negative, denormal), so UBSan sees every integer path with hostile ranges.
 * The model is $FUZZ_FVQ_MODEL, default models/rdae8.onnx; the seeds carry
 * its SHA-256 (scripts/fuzz_seeds.py).
 *   build/fuzz/fuzz_fvq build/fuzz/corpus/fvq */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "../../codegen/ir.h"
#include "../../codegen/lower_s8.h"
#include "../../host_tools/io/fvq.h"
#include "../../quant/interp.h"
#include "fuzz_common.h"

#ifndef FUZZ_ROOT
#define FUZZ_ROOT "."
#endif

static char model_path[4096];

int LLVMFuzzerInitialize(int *argc, char ***argv) {
  (void)argc, (void)argv;
  const char *m = getenv("FUZZ_FVQ_MODEL");
  snprintf(model_path, sizeof model_path, "%s", m ? m : FUZZ_ROOT "/models/rdae8.onnx");
  return 0;
}

static const float extremes[] = {NAN, INFINITY, -INFINITY, 1e30f, -1e30f, 3.0e38f, -5.0f, 1e-45f, -1e-40f, 0.0f, 1.0f, 65504.0f};

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  const char *path = fuzz_file(data, size);
  fv_graph g;
  fv_error err = {0};
  if (fv_onnx_load(model_path, &g, &err)) {
    fprintf(stderr, "fuzz_fvq: %s\n", err.msg);
    abort();
  }
  fv_bind bind = {.height = 16, .width = 16};
  if (fv_graph_prepare(&g, &bind, &err)) {
    fprintf(stderr, "fuzz_fvq: %s\n", err.msg);
    abort();
  }
  fv_storage *choice = calloc((size_t)g.num_nodes + 1, sizeof *choice);
  for (int n = 0; n < g.num_nodes; n++) choice[n] = FV_STORE_S8;
  fv_fvq_info info;
  if (fv_fvq_read(path, &g, &info, choice, &err) != FV_OK) {
    fuzz_check_message(&err, path);
  } else {
    fv_graph_set_precision(&g, info.mixed ? FV_MODE_MIXED : FV_MODE_INT8, choice);
    if (fv_graph_lower_s8(&g, &err) != FV_OK) {
      fuzz_check_message(&err, NULL);
    } else {
      fv_interp in;
      if (fv_interp_init(&in, &g, FV_PRECISION_FP32, &err) == FV_OK) {
        for (int i = 0; i < g.num_inputs; i++) {
          int t = g.inputs[i];
          int64_t n = fv_tensor_count(&g.tensors[t]);
          float *x = malloc((size_t)n * sizeof *x + 1);
          for (int64_t k = 0; x && k < n; k++) x[k] = extremes[(k + i + size) % (sizeof extremes / sizeof *extremes)];
          if (x) fv_interp_write(&in, t, x);
          free(x);
        }
        if (fv_interp_run(&in, &err) != FV_OK) fuzz_check_message(&err, NULL);
        for (int i = 0; i < g.num_outputs; i++) {
          int t = g.outputs[i];
          int64_t n = fv_tensor_count(&g.tensors[t]);
          float *y = malloc((size_t)n * sizeof *y + 1);
          if (!y) continue;
          fv_interp_read(&in, t, y);
          free(y);
        }
        fv_interp_free(&in);
      }
    }
  }
  free(choice);
  fv_graph_free(&g);
  return 0;
}
