/* IEEE binary16 conversions, exact, for targets without native fp16. */
#ifndef FOVEA_FP16_H
#define FOVEA_FP16_H

#include <stddef.h>
#include <stdint.h>

#define FV_F16_MAX 65504.0f

/* Round to nearest, ties to even; overflow gives +-Inf, NaN stays NaN. */
uint16_t fv_f16_from_f32(float x);
float fv_f32_from_f16(uint16_t h);

/* x rounded to binary16 and back, saturated at +-65504 (+-Inf too), NaN -> 0.
 * Returns how many finite values had to saturate. */
size_t fv_round_f16_ref(float *x, size_t n);

#endif
