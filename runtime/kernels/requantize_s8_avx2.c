/* Requantization (Concat), AVX2: the 32-bit form of ukernels.h on 8 int32
 * lanes (vpmulld), 32 bytes per step; table lookups stay scalar (a 256-entry
 * table takes 16 vpshufb per vector, no faster than the loads).  Bit-exact
 * with fv_requantize_s8_ref; n outside fv_rq32_ok: the reference. */
#include "ukernels.h"

#if defined(__AVX2__)
#include <immintrin.h>

void fv_lut_s8_avx2(const int8_t table[256], const int8_t *x, int8_t *y, size_t n) { fv_lut_s8_ref(table, x, y, n); }

static inline __m256i rq8(__m256i q, __m256i zpi, __m256i mh, __m256i ml, __m256i rnd, __m128i sh, __m256i zpo) {
  const __m256i d = _mm256_sub_epi32(q, zpi);
  const __m256i h = _mm256_mullo_epi32(d, mh), l = _mm256_srai_epi32(_mm256_mullo_epi32(d, ml), 16);
  return _mm256_add_epi32(_mm256_sra_epi32(_mm256_add_epi32(_mm256_add_epi32(h, l), rnd), sh), zpo);
}

static inline __m256i load8(const int8_t *p) { return _mm256_cvtepi8_epi32(_mm_loadl_epi64((const __m128i *)(const void *)p)); }

void fv_requantize_s8_avx2(const int8_t *x, size_t n, int32_t in_zp, fv_requant rq, int32_t out_zp, int8_t *y) {
  if (!fv_rq32_ok(rq.n)) {
    fv_requantize_s8_ref(x, n, in_zp, rq, out_zp, y);
    return;
  }
  const __m256i zpi = _mm256_set1_epi32(in_zp), mh = _mm256_set1_epi32(rq.m >> 16), ml = _mm256_set1_epi32(rq.m & 0xffff);
  const __m256i rnd = _mm256_set1_epi32(1 << (rq.n - 17)), zpo = _mm256_set1_epi32(out_zp);
  const __m128i sh = _mm_cvtsi32_si128(rq.n - 16);
  const __m256i order = _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7);
  size_t i = 0;
  for (; i + 32 <= n; i += 32) {
    const __m256i r0 = rq8(load8(x + i), zpi, mh, ml, rnd, sh, zpo), r1 = rq8(load8(x + i + 8), zpi, mh, ml, rnd, sh, zpo);
    const __m256i r2 = rq8(load8(x + i + 16), zpi, mh, ml, rnd, sh, zpo), r3 = rq8(load8(x + i + 24), zpi, mh, ml, rnd, sh, zpo);
    /* saturating packs clamp to [-128, 127], as the reference does */
    const __m256i p = _mm256_packs_epi16(_mm256_packs_epi32(r0, r1), _mm256_packs_epi32(r2, r3));
    _mm256_storeu_si256((__m256i *)(void *)(y + i), _mm256_permutevar8x32_epi32(p, order));
  }
  if (i < n) fv_requantize_s8_ref(x + i, n - i, in_zp, rq, out_zp, y + i);
}

#else

void fv_lut_s8_avx2(const int8_t table[256], const int8_t *x, int8_t *y, size_t n) { fv_lut_s8_ref(table, x, y, n); }
void fv_requantize_s8_avx2(const int8_t *x, size_t n, int32_t in_zp, fv_requant rq, int32_t out_zp, int8_t *y) {
  fv_requantize_s8_ref(x, n, in_zp, rq, out_zp, y);
}

#endif
