/* libFuzzer: the latency-budget file (fv_budgets_load, budgets/budgets.txt;
 * host_tools/latency.c), then lookups of what it returned.
 *   build/fuzz/fuzz_budget build/fuzz/corpus/budget */
#include <string.h>

#include "../../host_tools/latency.h"
#include "fuzz_common.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  const char *path = fuzz_file(data, size);
  fv_budgets b;
  fv_error err = {0};
  if (fv_budgets_load(path, &b, &err) != FV_OK) {
    fuzz_check_message(&err, path);
    return 0;
  }
  FUZZ_CHECK(b.version == 1 && b.num >= 0, "version %d, %d budgets", b.version, b.num);
  for (int i = 0; i < b.num; i++) {
    const fv_budget *x = &b.items[i];
    FUZZ_CHECK(x->ms > 0 && x->width > 0 && x->height > 0, "budget %d: %gms at %lldx%lld", i, x->ms,
               (long long)x->width, (long long)x->height);
    FUZZ_CHECK(fv_budgets_find(&b, x->model, x->board, x->width, x->height, x->precision) == x,
               "budget %d is not the one found for its key", i);
  }
  fv_budgets_free(&b);
  return 0;
}
