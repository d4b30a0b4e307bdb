/* int8 max pooling, any window, stride and padding, NEON (AArch64 and ARMv7):
 * the separable driver (maxpool_s8.h) with 16-byte VMAX loops; stride 2 keeps
 * the even bytes by VLD2.  Bit-exact with fv_pool2d_s8_ref (FV_POOL_MAX). */
#include "maxpool_s8.h"

#if defined(__ARM_NEON)
#include <arm_neon.h>

static void max3_neon(const int8_t *a, const int8_t *b, const int8_t *c, int8_t *y, int n) {
  int i = 0;
  for (; i + 16 <= n; i += 16) vst1q_s8(y + i, vmaxq_s8(vmaxq_s8(vld1q_s8(a + i), vld1q_s8(b + i)), vld1q_s8(c + i)));
  fv_max3_s8_from(i, a, b, c, y, n);
}

static void window_max_neon(const int8_t *x, int k, int8_t *y, int n) {
  int j = 0;
  if (k == 3)  /* the common window, unrolled */
    for (; j + 16 <= n; j += 16) vst1q_s8(y + j, vmaxq_s8(vmaxq_s8(vld1q_s8(x + j), vld1q_s8(x + j + 1)), vld1q_s8(x + j + 2)));
  for (; j + 16 <= n; j += 16) {
    int8x16_t m = vld1q_s8(x + j);
    for (int i = 1; i < k; i++) m = vmaxq_s8(m, vld1q_s8(x + j + i));
    vst1q_s8(y + j, m);
  }
  fv_window_max_s8_from(j, x, k, y, n);
}

static void evens_neon(const int8_t *x, int8_t *y, int n) {
  int j = 0;
  for (; j + 16 < n; j += 16) vst1q_s8(y + j, vld2q_s8(x + 2 * j).val[0]);  /* not <=: x holds 2 n - 1 */
  fv_evens_s8_from(j, x, y, n);
}

void fv_maxpool_s8_neon(const fv_pool2d_params *p, const int8_t *x, int8_t *y, int r0, int r1) {
  fv_maxpool_s8_with(max3_neon, window_max_neon, evens_neon, p, x, y, r0, r1);
}

#else

void fv_maxpool_s8_neon(const fv_pool2d_params *p, const int8_t *x, int8_t *y, int r0, int r1) {
  fv_maxpool_s8_scalar(p, x, y, r0, r1);
}

#endif
