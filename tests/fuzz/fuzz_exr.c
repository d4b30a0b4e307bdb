/* libFuzzer: EXR frames through fv_exr_read (OpenEXRCore underneath: scanline
 * and tiled, every compression), then the lookups the frame binder makes.
 *   build/fuzz/fuzz_exr build/fuzz/corpus/exr */
#include <math.h>
#include <string.h>

#include "../../host_tools/io/exr.h"
#include "fuzz_common.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  const char *path = fuzz_file(data, size);
  fv_exr_image img;
  fv_error err = {0};
  if (fv_exr_read(path, &img, &err) != FV_OK) {
    fuzz_check_message(&err, path);
    FUZZ_CHECK(img.num_channels == 0 && img.planes == NULL, "a failed read left an image behind");
    return 0;
  }
  FUZZ_CHECK(img.width >= 1 && img.height >= 1 && img.num_channels >= 1, "%dx%d, %d channels", img.width,
             img.height, img.num_channels);
  /* every plane is width*height floats (ASan checks the bounds) */
  volatile float sink = 0;
  size_t plane = (size_t)img.width * (size_t)img.height;
  for (int c = 0; c < img.num_channels; c++) {
    FUZZ_CHECK(img.channel_names[c] && img.planes[c], "channel %d", c);
    FUZZ_CHECK(fv_exr_find_channel(&img, img.channel_names[c]) >= 0, "channel %s not found", img.channel_names[c]);
    sink += img.planes[c][0] + img.planes[c][plane - 1];
  }
  (void)fv_exr_find_channel(&img, "color.R");
  double v;
  for (int i = 0; i < img.num_float_attrs; i++)
    FUZZ_CHECK(fv_exr_float_attr(&img, path, img.float_attr_names[i], &v, &err) == FV_OK, "attr %s",
               img.float_attr_names[i]);
  if (fv_exr_float_attr(&img, path, "fovea.no_such_attribute", &v, &err) != FV_OK) fuzz_check_message(&err, path);
  fv_exr_free(&img);
  return 0;
}
