/* int8 Add of two scales, portable C: the reference's int64 arithmetic without
 * its broadcast index computation (a_step/b_step 0 or 1). */
#include "ukernels.h"

void fv_add_s8_scalar(const fv_add_s8_params *p, const int8_t *a, int a_step, const int8_t *b, int b_step, int8_t *y,
                      size_t n) {
  const int64_t rnd = (int64_t)1 << (p->n - 1);
  const int sa = a_step != 0, sb = b_step != 0;
  for (size_t i = 0; i < n; i++) {
    int64_t acc = (int64_t)(a[i * sa] - p->a_zp) * p->ka + (int64_t)(b[i * sb] - p->b_zp) * p->kb;
    y[i] = fv_clamp_s8(p->out_zp + (int32_t)((acc + rnd) >> p->n), p->out_min, p->out_max);
  }
}
