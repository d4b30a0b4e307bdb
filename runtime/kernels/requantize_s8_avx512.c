/* Requantization (Concat) and table lookup, AVX-512 VBMI: the 256-entry table
 * in four zmm, two vpermi2b (128 entries each) and a select on the index's sign
 * bit per 64 bytes.  Bit-exact with fv_requantize_s8_ref / fv_lut_s8_ref. */
#include "ukernels.h"

#if defined(__AVX512F__) && defined(__AVX512BW__) && defined(__AVX512VBMI__)
#include <immintrin.h>

void fv_lut_s8_avx512(const int8_t table[256], const int8_t *x, int8_t *y, size_t n) {
  /* indexed by the raw byte: entries 0..127 for q >= 0, 128..255 for q < 0 */
  const __m512i t0 = _mm512_loadu_si512(table + 128), t1 = _mm512_loadu_si512(table + 192);
  const __m512i t2 = _mm512_loadu_si512(table), t3 = _mm512_loadu_si512(table + 64);
  size_t i = 0;
  for (; i + 64 <= n; i += 64) {
    const __m512i v = _mm512_loadu_si512(x + i);
    const __m512i lo = _mm512_permutex2var_epi8(t0, v, t1), hi = _mm512_permutex2var_epi8(t2, v, t3);
    _mm512_storeu_si512(y + i, _mm512_mask_blend_epi8(_mm512_movepi8_mask(v), lo, hi));
  }
  if (i < n) {
    const __mmask64 k = _cvtu64_mask64(~0ull >> (64 - (n - i)));
    const __m512i v = _mm512_maskz_loadu_epi8(k, x + i);
    const __m512i lo = _mm512_permutex2var_epi8(t0, v, t1), hi = _mm512_permutex2var_epi8(t2, v, t3);
    _mm512_mask_storeu_epi8(y + i, k, _mm512_mask_blend_epi8(_mm512_movepi8_mask(v), lo, hi));
  }
}

void fv_requantize_s8_avx512(const int8_t *x, size_t n, int32_t in_zp, fv_requant rq, int32_t out_zp, int8_t *y) {
  int8_t t[256];
  for (int q = -128; q < 128; q++) t[q + 128] = fv_requantize_s8_entry(q, in_zp, rq, out_zp);
  fv_lut_s8_avx512(t, x, y, n);
}

#else

void fv_lut_s8_avx512(const int8_t table[256], const int8_t *x, int8_t *y, size_t n) { fv_lut_s8_ref(table, x, y, n); }
void fv_requantize_s8_avx512(const int8_t *x, size_t n, int32_t in_zp, fv_requant rq, int32_t out_zp, int8_t *y) {
  fv_requantize_s8_ref(x, n, in_zp, rq, out_zp, y);
}

#endif
