/* libFuzzer: V4L2 camera frames into model tensors (fv_frame_check,
 * fv_frame_to_nchw).  The first 16 bytes pick the frame description (format,
 * size, stride, matrix, range) and the tensor (channels, size); the rest is
 * the frame, in a buffer of exactly that many bytes so any read past it is
 * an ASan report.  Promises checked: a frame that passes is converted, every
 * value in [0, 1], nothing written outside the tensor.
 *   build/fuzz/fuzz_frame_convert build/fuzz/corpus/frame_convert */
#include <math.h>
#include <string.h>

#include "../../runtime/platform/frame_convert.h"
#include "fuzz_common.h"

static uint32_t u16(const uint8_t *p) { return (uint32_t)p[0] | (uint32_t)p[1] << 8; }

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  if (size < 16) return 0;
  fv_frame_desc d;
  /* formats and enums beyond the valid ones are kept: the check must refuse them */
  d.format = (fv_pixfmt)(data[0] % (FV_PIX_COUNT + 1));
  d.width = (int)(u16(data + 1) % 600) - 8;   /* -8 .. 591 */
  d.height = (int)(u16(data + 3) % 600) - 8;
  size_t min = d.width > 0 ? fv_frame_min_stride(d.format, d.width) : 0;
  d.stride = data[5] & 0x80 ? (size_t)u16(data + 6) : min + (data[6] & 0x1f);
  if (data[5] & 0x40) d.stride = (size_t)1 << (data[7] % 30);  /* huge strides */
  d.matrix = (fv_ycbcr_matrix)(data[8] % 3);
  d.range = (fv_ycbcr_range)(data[9] % 3);
  int channels = data[10] % 4;
  int out_w = (int)(u16(data + 11) % 80) - 2, out_h = (int)(u16(data + 13) % 80) - 2;
  size_t bytes = size - 16;
  uint8_t *frame = malloc(bytes ? bytes : 1);
  memcpy(frame, data + 16, bytes);

  fv_error err = {0};
  fv_status chk = fv_frame_check(&d, &err);
  if (chk != FV_OK) FUZZ_CHECK(err.msg[0] != 0, "fv_frame_check failed without a message");
  size_t need = chk == FV_OK ? fv_frame_min_bytes(&d) : 0;
  size_t plane = out_w > 0 && out_h > 0 ? (size_t)out_w * (size_t)out_h : 0;
  size_t n = plane * (size_t)(channels > 0 ? channels : 1);
  /* the tensor with a guard of NaNs after it */
  float *dst = malloc((n + 16) * sizeof *dst);
  for (size_t i = 0; i < n + 16; i++) dst[i] = NAN;
  fv_status st = fv_frame_to_nchw(&d, frame, bytes, dst, channels, out_h, out_w, &err);
  if (chk != FV_OK) FUZZ_CHECK(st != FV_OK, "fv_frame_check refused the frame but the conversion accepted it");
  if (st == FV_OK) {
    FUZZ_CHECK(chk == FV_OK && bytes >= need, "converted a frame that fails its check (%zu bytes, need %zu)", bytes, need);
    FUZZ_CHECK(channels == 1 || channels == 3, "converted into %d channels", channels);
    for (size_t i = 0; i < n; i++) FUZZ_CHECK(dst[i] >= 0.0f && dst[i] <= 1.0f, "value %g at %zu", (double)dst[i], i);
    for (size_t i = n; i < n + 16; i++) FUZZ_CHECK(isnan(dst[i]), "wrote past the tensor at %zu", i);
  } else {
    FUZZ_CHECK(err.msg[0] != 0, "failed without a message");
  }
  free(dst);
  free(frame);
  return 0;
}
