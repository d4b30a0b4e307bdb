/* KernelApply int8, AVX2: 8 output pixels per step (vpmulld on int32 lanes),
 * the taps in the reference's order, then the reference's requantization on
 * 64-bit products (conv2d_s8_ymm_epilogue.h).  The pixels within r of the left
 * and right edges, where taps clamp, take the reference's per-pixel sum
 * (fv_kernel_apply_s8_pixel).  Bit-exact with fv_kernel_apply_s8_rows_ref: the
 * lowering keeps |acc * M| below 2^31 - 2^8 (M < 64, docs/numerics.md), so the
 * low 32 bits of the shifted product, plus the zero point, are the value. */
#include "kernel_apply.h"

#if defined(__AVX2__)
#include <immintrin.h>
#include <string.h>

#include "conv2d_s8.h"

#define INLINE static inline __attribute__((always_inline))
#include "conv2d_s8_ymm_epilogue.h"

INLINE __m256i load8(const int8_t *p) { return _mm256_cvtepi8_epi32(_mm_loadl_epi64((const __m128i *)(const void *)p)); }

/* Output row oy of channel c, pixels [r, w - r) in steps of 8 where they fit. */
static int vector_row(const fv_kernel_apply_params *p, const fv_mul_s8_params *q, const int8_t *x, fv_rows_view xv,
                      const int8_t *w, fv_rows_view wv, int8_t *yrow, int c, int oy) {
  const int k = p->k, r = (k - 1) / 2, taps = k * k;
  const size_t wplane = (size_t)wv.rows * p->w;
  const int8_t *xrow[FV_KERNEL_APPLY_MAX_K];
  fv_kernel_apply_x_rows(p, x, xv, c, oy, xrow);
  const int8_t *wrow = w + (size_t)(oy - wv.row0) * p->w;
  const __m256i zx = _mm256_set1_epi32(q->a_zp), zw = _mm256_set1_epi32(q->b_zp), zo = _mm256_set1_epi32(q->out_zp);
  const __m256i lo = _mm256_set1_epi32(q->out_min), hi = _mm256_set1_epi32(q->out_max);
  const rq256 rq = rq_make(q->rq.m, q->rq.n);
  int ox = r;
  for (; ox + 8 <= p->w - r; ox += 8) {
    __m256i acc = _mm256_setzero_si256();
    for (int j = 0; j < taps; j++) {
      const __m256i wj = _mm256_sub_epi32(load8(wrow + (size_t)j * wplane + ox), zw);
      const __m256i xj = _mm256_sub_epi32(load8(xrow[j / k] + ox + j % k - r), zx);
      acc = _mm256_add_epi32(acc, _mm256_mullo_epi32(wj, xj));
    }
    __m256i v = _mm256_add_epi32(rq_apply(acc, &rq), zo);
    v = _mm256_min_epi32(_mm256_max_epi32(v, lo), hi);
    const __m256i p16 = _mm256_packs_epi32(v, v), p8 = _mm256_packs_epi16(p16, p16);  /* exact: clamped */
    _mm_storel_epi64((__m128i *)(void *)(yrow + ox),
                     _mm_unpacklo_epi32(_mm256_castsi256_si128(p8), _mm256_extracti128_si256(p8, 1)));
  }
  return ox;
}

#endif

void fv_kernel_apply_s8_rows_avx2(const fv_kernel_apply_params *p, const fv_mul_s8_params *q, const int8_t *x,
                                  fv_rows_view xv, const int8_t *w, fv_rows_view wv, int8_t *y, fv_rows_view yv, int oy0,
                                  int oy1) {
#if defined(__AVX2__)
  fv_kernel_apply_s8_rows_with(vector_row, p, q, x, xv, w, wv, y, yv, oy0, oy1);
#else  /* built without the ISA: the reference */
  fv_kernel_apply_s8_rows_ref(p, q, x, xv, w, wv, y, yv, oy0, oy1);
#endif
}
