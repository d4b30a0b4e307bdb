/* f16 convolution (docs/numerics.md, mode fp16), AVX2 with F16C (vcvtph2ps /
 * vcvtps2ph): bit-exact with the reference, like conv2d_f16_avx512.c, for x86
 * CPUs without AVX-512.
 *
 * Pixel-vectorized: one ymm holds 8 consecutive output pixels of one channel.
 * Input rows are widened to fp32 while they are repacked into the ring
 * ([phase][ic][column], zeros for padding); weights are widened (exactly) at
 * packing, [oc/4][k-step][nr].  One k-step is one input channel at one tap in
 * the reference's (ic, ky, kx) order, so every output is bias, then its taps
 * in that order.  Binary16 products are exact in fp32, so the fused
 * multiply-add (where __FMA__) and multiply-then-add give the same sums.
 * Tiles of mr (up to 3) vectors x nr (up to 4) channels: 12 accumulators, mr
 * inputs and one broadcast fill the 16 ymm registers.  F16C is assumed with
 * AVX2 (every AVX2 CPU has it); the dispatcher checks AVX2. */
#include "conv2d_s8.h"

#if defined(__AVX2__) && defined(__F16C__)
#include <immintrin.h>
#include <string.h>

#include "fovea/fp16.h"

#define NR 4
#define MR_MAX 3
#define INLINE static inline __attribute__((always_inline))

typedef struct tile_args {
  const uint8_t *x;    /* ring base + byte offset of the tile's first pixel */
  const int32_t *offs; /* [ksteps] */
  int ksteps;
  const float *w;      /* [ksteps][nr] */
  const float *bias;   /* nr biases, 8 floats apart (the channel records) */
  uint16_t *y;         /* first pixel of the block's first channel */
  size_t plane;        /* y's channel plane stride (L->y_plane) */
  int valid;           /* pixels to store */
  fv_activation act;
  int fused;           /* act is one of activate()'s; else fv_unary_f32 on the fp32 results */
} tile_args;

INLINE __m256 madd(__m256 acc, __m256 x, __m256 w) {
#if defined(__FMA__)
  return _mm256_fmadd_ps(x, w, acc);  /* exact product: the same as multiply-then-add */
#else
  return _mm256_add_ps(acc, _mm256_mul_ps(x, w));
#endif
}

/* Identity, ReLU, leaky ReLU and Clip, as fv_unary_f32 does them. */
INLINE __m256 activate(const tile_args *t, __m256 r) {
  const __m256 zero = _mm256_setzero_ps();
  switch (t->act.op) {
  case FV_UNARY_RELU: return _mm256_and_ps(r, _mm256_cmp_ps(r, zero, _CMP_GT_OQ));  /* NaN, -0 -> +0 */
  case FV_UNARY_LEAKY_RELU:
    return _mm256_blendv_ps(_mm256_mul_ps(r, _mm256_set1_ps(t->act.alpha)), r, _mm256_cmp_ps(r, zero, _CMP_GE_OQ));
  case FV_UNARY_CLIP: {
    const __m256 a = _mm256_set1_ps(t->act.alpha), b = _mm256_set1_ps(t->act.beta);
    r = _mm256_blendv_ps(r, b, _mm256_cmp_ps(r, b, _CMP_GT_OQ));
    return _mm256_blendv_ps(r, a, _mm256_cmp_ps(r, a, _CMP_LT_OQ));
  }
  default: return r;
  }
}

/* Saturate at +-65504 (NaN compares false and stays NaN), round to nearest
 * even, store the valid pixels. */
INLINE void store8(const tile_args *t, __m256 r, int v, int j) {
  const __m256 m = _mm256_set1_ps(65504.0f), mn = _mm256_set1_ps(-65504.0f);
  r = _mm256_blendv_ps(r, m, _mm256_cmp_ps(r, m, _CMP_GT_OQ));
  r = _mm256_blendv_ps(r, mn, _mm256_cmp_ps(r, mn, _CMP_LT_OQ));
  const __m128i h = _mm256_cvtps_ph(r, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  uint16_t *dst = t->y + t->plane * j + 8 * v;
  const int n = t->valid - 8 * v;
  if (n >= 8) {
    _mm_storeu_si128((__m128i *)(void *)dst, h);
  } else if (n > 0) {
    uint16_t tmp[8];
    _mm_storeu_si128((__m128i *)(void *)tmp, h);
    memcpy(dst, tmp, sizeof *dst * (size_t)n);
  }
}

#define V3(M, j) M(0, j) M(1, j) M(2, j)
#define ALL(M) V3(M, 0) V3(M, 1) V3(M, 2) V3(M, 3)
#define LIVE(v, j) ((v) < mr && (j) < nr)

INLINE void tile(const tile_args *t, const int nr, const int mr) {
  const __m256 zero = _mm256_setzero_ps();
#define INIT(v, j) __m256 a##v##j = LIVE(v, j) ? _mm256_set1_ps(t->bias[8 * (j)]) : zero;
  ALL(INIT)
  const float *w = t->w;
  for (int k = 0; k < t->ksteps; k++) {
    const float *xk = (const float *)(const void *)(t->x + t->offs[k]);
#define LOADX(v) const __m256 x##v = (v) < mr ? _mm256_loadu_ps(xk + 8 * (v)) : zero;
    LOADX(0) LOADX(1) LOADX(2)
#define MACJ(j)                                   \
  if ((j) < nr) {                                 \
    const __m256 wj = _mm256_broadcast_ss(w + (j)); \
    if (0 < mr) a0##j = madd(a0##j, x0, wj);      \
    if (1 < mr) a1##j = madd(a1##j, x1, wj);      \
    if (2 < mr) a2##j = madd(a2##j, x2, wj);      \
  }
    MACJ(0) MACJ(1) MACJ(2) MACJ(3)
    w += nr;
  }
  if (t->fused) {
#define STORE(v, j) if (LIVE(v, j)) store8(t, activate(t, a##v##j), v, j);
    ALL(STORE)
  } else {  /* all accumulators to the stack before the first call (ymm are caller-saved) */
    float buf[MR_MAX * NR][8];
#define SPILL(v, j) if (LIVE(v, j)) _mm256_storeu_ps(buf[(v) * nr + (j)], a##v##j);
    ALL(SPILL)
    for (int v = 0; v < mr; v++)
      for (int j = 0; j < nr; j++) {
        float *b = buf[v * nr + j];
        for (int i = 0; i < 8; i++) b[i] = fv_unary_f32(t->act, b[i]);
        store8(t, _mm256_loadu_ps(b), v, j);
      }
  }
#undef INIT
#undef LOADX
#undef MACJ
#undef STORE
#undef SPILL
}

typedef void (*tile_fn)(const tile_args *);
#define DEF(N, M) \
  static void tile_##N##_##M(const tile_args *t) { tile(t, N, M); }
#define DEF3(N) DEF(N, 1) DEF(N, 2) DEF(N, 3)
DEF3(1) DEF3(2) DEF3(3) DEF3(4)
#define ROW3(N) {tile_##N##_1, tile_##N##_2, tile_##N##_3}
static const tile_fn tiles[NR][MR_MAX] = {ROW3(1), ROW3(2), ROW3(3), ROW3(4)};

static void repack(const fv_conv_layout *L, const fv_conv2d_params *g, const void *xv, int iy, int32_t in_zp,
                   uint8_t *slot) {
  if (L->phases > 1) {  /* strided: the generic repacking (scalar, exact widening) */
    fv_conv_repack_generic(L, g, xv, iy, in_zp, slot);
    return;
  }
  const uint16_t *x = xv;
  const size_t in_plane = L->x_plane;
  int q_lo, q_hi;
  fv_conv_phase_range(g, L, 0, &q_lo, &q_hi);
  const int ix0 = q_lo - g->pad_left, n = q_hi - q_lo;
  for (int ic = 0; ic < g->in_c; ic++) {
    uint8_t *plane = slot + (size_t)ic * L->plane_bytes;
    fv_conv_fill_edges(L, q_lo, q_hi, 0, plane);
    if (n <= 0) continue;
    const uint16_t *r = x + ic * in_plane + (size_t)(iy - L->x_row0) * g->in_w + ix0;
    float *dst = (float *)(void *)plane + q_lo;
    int i = 0;
    for (; i + 8 <= n; i += 8) _mm256_storeu_ps(dst + i, _mm256_cvtph_ps(_mm_loadu_si128((const __m128i *)(const void *)(r + i))));
    for (; i < n; i++) dst[i] = fv_f16_widen(r[i]);
  }
}

static void run(const fv_conv_layout *L, const fv_conv2d_params *g, const void *packed, const uint16_t *x,
                uint16_t *y, int oy0, int oy1, void *scratch) {
  const fv_conv_chan *ch = (const fv_conv_chan *)(const void *)((const uint8_t *)packed + L->chan_off);
  const uint8_t *wb = (const uint8_t *)packed + L->w_off;
  fv_conv_ring ring;
  fv_conv_ring_init(&ring, L, scratch);
  memset(ring.base, 0, L->slot_bytes);
  const size_t plane = L->y_plane, block_stride = (size_t)L->ksteps * NR * 4;
  const int nvec = (g->out_w + 7) / 8;
  const int fused = g->act.op == FV_UNARY_IDENTITY || g->act.op == FV_UNARY_RELU ||
                    g->act.op == FV_UNARY_LEAKY_RELU || g->act.op == FV_UNARY_CLIP;
  tile_args t = {.offs = ring.offs, .ksteps = L->ksteps, .plane = plane, .act = g->act, .fused = fused};
  for (int oy = oy0; oy < oy1; oy++) {
    fv_conv_ring_row(&ring, L, g, x, oy, 0, repack);
    for (int b = 0; b < L->blocks; b++)  /* block-major: a block's weights stay in L1 */
      for (int v0 = 0; v0 < nvec; v0 += MR_MAX) {
        const int mr = nvec - v0 < MR_MAX ? nvec - v0 : MR_MAX, ox0 = 8 * v0;
        t.x = ring.base + (size_t)ox0 * 4;
        t.valid = g->out_w - ox0;
        const int nr = g->out_c - b * NR < NR ? g->out_c - b * NR : NR;
        t.w = (const float *)(const void *)(wb + block_stride * b);
        t.bias = (const float *)(const void *)&ch[b * NR].bias;
        t.y = y + plane * (b * NR) + (size_t)(oy - L->y_row0) * g->out_w + ox0;
        tiles[nr - 1][mr - 1](&t);
      }
  }
}

fv_conv2d_f16_run_fn fv_conv2d_f16_avx2_kernel(void) { return run; }

#else
fv_conv2d_f16_run_fn fv_conv2d_f16_avx2_kernel(void) { return NULL; }
#endif
