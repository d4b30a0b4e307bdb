/* libFuzzer: both .npy readers — the host's fv_npy_read (host_tools/io/npy.c,
 * every dtype into a heap array) and the target's fv_npy_probe/fv_npy_load
 * (runtime/platform/npy_frame.c, <f4 and |u1 into caller memory, what
 * model_run and fovea-board read frames with) — with their promises checked:
 * the element count is the product of the dims and the data holds that many.
 *   build/fuzz/fuzz_npy build/fuzz/corpus/npy */
#include <string.h>

#include "../../host_tools/io/npy.h"
#include "../../runtime/platform/npy_frame.h"
#include "fuzz_common.h"

static void host_reader(const char *path) {
  fv_array a;
  fv_error err = {0};
  if (fv_npy_read(path, &a, &err) != FV_OK) {
    fuzz_check_message(&err, path);
    return;
  }
  FUZZ_CHECK(a.rank >= 0 && a.rank <= FV_MAX_RANK, "rank %d", a.rank);
  unsigned __int128 count = 1;
  for (int i = 0; i < a.rank; i++) {
    FUZZ_CHECK(a.dims[i] >= 0, "dim %d is %lld", i, (long long)a.dims[i]);
    count *= (unsigned __int128)a.dims[i];
  }
  FUZZ_CHECK(count == (unsigned __int128)fv_array_count(&a), "count %zu, dims say more", fv_array_count(&a));
  volatile float sink = 0;
  if (count) sink += a.data[0] + a.data[count - 1];
  fv_array_free(&a);
}

static void target_reader(const char *path, size_t file_size) {
  fv_npy_info info;
  fv_error err = {0};
  if (fv_npy_probe(path, &info, &err) != FV_OK) {
    fuzz_check_message(&err, path);
    return;
  }
  FUZZ_CHECK(info.rank >= 1 && info.rank <= FV_NPY_MAX_RANK, "rank %d", info.rank);
  unsigned __int128 count = 1;
  for (int i = 0; i < info.rank; i++) {
    FUZZ_CHECK(info.dims[i] >= 0, "dim %d is %lld", i, (long long)info.dims[i]);
    count *= (unsigned __int128)info.dims[i];
  }
  size_t item = info.dtype == FV_NPY_F32 ? 4 : 1;
  FUZZ_CHECK(count * item == (unsigned __int128)info.bytes, "header says %zu bytes of data, its dims 2^64 * %llu + %llu elements",
             info.bytes, (unsigned long long)(count >> 64), (unsigned long long)count);
  /* a buffer exactly as large as the header claims (when that fits the file) */
  if (info.bytes > file_size) return;
  unsigned char *buf = malloc(info.bytes ? info.bytes : 1);
  if (!buf) return;
  fv_npy_info again;
  if (fv_npy_load(path, buf, info.bytes, &again, &err) != FV_OK) fuzz_check_message(&err, path);
  else FUZZ_CHECK(again.bytes == info.bytes, "probe and load disagree");
  /* and one byte too small: must be refused, not overrun */
  if (info.bytes && fv_npy_load(path, buf, info.bytes - 1, &again, &err) == FV_OK)
    FUZZ_CHECK(0, "a %zu-byte payload accepted into %zu bytes", info.bytes, info.bytes - 1);
  free(buf);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  const char *path = fuzz_file(data, size);
  host_reader(path);
  target_reader(path, size);
  return 0;
}
