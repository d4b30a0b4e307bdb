/* libFuzzer: Chrome/Perfetto traces of model_run_profile (fv_trace_load: a
 * JSON parser and the per-layer statistics; host_tools/latency.c), read by
 * fovea profile and fovea budget.
 *   build/fuzz/fuzz_trace build/fuzz/corpus/trace -dict=build/fuzz/trace.dict */
#include <math.h>
#include <string.h>

#include "../../host_tools/latency.h"
#include "fuzz_common.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  const char *path = fuzz_file(data, size);
  fv_trace t;
  fv_error err = {0};
  int skip = size ? data[0] % 3 : 0;
  if (fv_trace_load(path, skip, &t, &err) != FV_OK) {
    fuzz_check_message(&err, path);
    return 0;
  }
  FUZZ_CHECK(t.num_frames >= 0 && t.num_layers >= 0, "%d frames, %d layers", t.num_frames, t.num_layers);
  for (int i = 0; i < t.num_layers; i++) {
    volatile double s = t.layers[i].median_ms + t.layers[i].p99_ms;
    (void)s;
  }
  fv_trace_free(&t);
  return 0;
}
