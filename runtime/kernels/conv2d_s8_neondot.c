/* int8 convolution, NEON with the dot-product extension (SDOT by element:
 * Cortex-A55/A76/A78, AArch64 or AArch32): bit-exact with fv_conv2d_s8_ref.
 *
 * Pixel-vectorized: input rows are repacked as [phase][ic/4][column][4] int8
 * (x itself, padding in_zp, so the bias in the blob holds bias - in_zp *
 * sum(w)); one 16-byte load is 4 pixels x 4 channels of one tap.  Weights are
 * packed [oc/8][k-step][8][4] int8 (channels zero-padded to 8): vdotq_laneq_s32
 * multiplies the 4 pixels by the 4 weights of one output channel (a lane of
 * the weight vector) and adds the 4-term sums into int32.  AArch64 tiles 8
 * pixels x 8 channels (16 accumulators); AArch32 8 pixels x 4 channels.
 * Requantization as in conv2d_s8_neon.c: vmull_s32 + vrshlq_s64 by -n, the
 * reference's rounding exactly. */
#include "conv2d_s8.h"

#if defined(__ARM_NEON) && defined(__ARM_FEATURE_DOTPROD)
#include <arm_neon.h>
#include <string.h>

#define NR 8
#define INLINE static inline __attribute__((always_inline))

typedef struct rqn {
  int32x2_t m;
  int64x2_t sh;
} rqn;

INLINE rqn rq_make(int32_t m, int32_t n) {
  rqn r = {vdup_n_s32(m), vdupq_n_s64(-(int64_t)n)};
  return r;
}

/* low 32 bits of ((int64)acc * m + 2^(n-1)) >> n, per lane */
INLINE int32x4_t rq_apply(int32x4_t acc, rqn r) {
  const int64x2_t lo = vrshlq_s64(vmull_s32(vget_low_s32(acc), r.m), r.sh);
  const int64x2_t hi = vrshlq_s64(vmull_s32(vget_high_s32(acc), r.m), r.sh);
  return vcombine_s32(vmovn_s64(lo), vmovn_s64(hi));
}

typedef struct out_ctx {
  int leaky;
  int32x4_t zp, lo, hi;
} out_ctx;

/* 8 pixels of one channel (two accumulators) -> int8, stored up to n of them */
INLINE void store8(const out_ctx *o, int32x4_t a0, int32x4_t a1, const fv_conv_chan *c, int8_t *dst, int n) {
  const rqn rp = rq_make(c->m_pos, c->n_pos);
  int32x4_t r0 = rq_apply(a0, rp), r1 = rq_apply(a1, rp);
  if (o->leaky) {
    const rqn rn = rq_make(c->m_neg, c->n_neg);
    const int32x4_t z = vdupq_n_s32(0);
    r0 = vbslq_s32(vcltq_s32(a0, z), rq_apply(a0, rn), r0);
    r1 = vbslq_s32(vcltq_s32(a1, z), rq_apply(a1, rn), r1);
  }
  r0 = vminq_s32(vmaxq_s32(vaddq_s32(r0, o->zp), o->lo), o->hi);
  r1 = vminq_s32(vmaxq_s32(vaddq_s32(r1, o->zp), o->lo), o->hi);
  const int8x8_t b = vmovn_s16(vcombine_s16(vmovn_s32(r0), vmovn_s32(r1)));  /* exact: clamped */
  if (n >= 8) {
    vst1_s8(dst, b);
  } else {
    int8_t tmp[8];
    vst1_s8(tmp, b);
    memcpy(dst, tmp, (size_t)n);
  }
}

#if defined(__aarch64__)
/* 8 pixels x 8 channels.  x: first pixel in the ring; w: [ksteps][8][4]. */
static void tile(const uint8_t *x, const int32_t *offs, int ksteps, const int8_t *w, const fv_conv_chan *ch,
                 const out_ctx *o, int8_t *y, size_t plane, int n) {
#define INIT(j) int32x4_t a##j##0 = vdupq_n_s32(ch[j].bias), a##j##1 = a##j##0;
  INIT(0) INIT(1) INIT(2) INIT(3) INIT(4) INIT(5) INIT(6) INIT(7)
  for (int k = 0; k < ksteps; k++) {
    const int8_t *xk = (const int8_t *)x + offs[k];
    const int8x16_t x0 = vld1q_s8(xk), x1 = vld1q_s8(xk + 16);
    const int8x16_t w0 = vld1q_s8(w + 32 * k), w1 = vld1q_s8(w + 32 * k + 16);
#define MAC(j, wv, l) a##j##0 = vdotq_laneq_s32(a##j##0, x0, wv, l), a##j##1 = vdotq_laneq_s32(a##j##1, x1, wv, l);
    MAC(0, w0, 0) MAC(1, w0, 1) MAC(2, w0, 2) MAC(3, w0, 3) MAC(4, w1, 0) MAC(5, w1, 1) MAC(6, w1, 2) MAC(7, w1, 3)
  }
#define STORE(j) store8(o, a##j##0, a##j##1, ch + j, y + plane * j, n);
  STORE(0) STORE(1) STORE(2) STORE(3) STORE(4) STORE(5) STORE(6) STORE(7)
#undef INIT
#undef MAC
#undef STORE
}
#define TILE_NR 8
#else
/* AArch32: 8 pixels x 4 channels (half of an 8-channel block). */
static void tile(const uint8_t *x, const int32_t *offs, int ksteps, const int8_t *w, const fv_conv_chan *ch,
                 const out_ctx *o, int8_t *y, size_t plane, int n) {
#define INIT(j) int32x4_t a##j##0 = vdupq_n_s32(ch[j].bias), a##j##1 = a##j##0;
  INIT(0) INIT(1) INIT(2) INIT(3)
  for (int k = 0; k < ksteps; k++) {
    const int8_t *xk = (const int8_t *)x + offs[k];
    const int8x16_t x0 = vld1q_s8(xk), x1 = vld1q_s8(xk + 16);
    const int8x8_t wl = vld1_s8(w + 32 * k), wh = vld1_s8(w + 32 * k + 8);
#define MAC(j, wv, l) a##j##0 = vdotq_lane_s32(a##j##0, x0, wv, l), a##j##1 = vdotq_lane_s32(a##j##1, x1, wv, l);
    MAC(0, wl, 0) MAC(1, wl, 1) MAC(2, wh, 0) MAC(3, wh, 1)
  }
#define STORE(j) store8(o, a##j##0, a##j##1, ch + j, y + plane * j, n);
  STORE(0) STORE(1) STORE(2) STORE(3)
#undef INIT
#undef MAC
#undef STORE
}
#define TILE_NR 4
#endif

static void repack(const fv_conv_layout *L, const fv_conv2d_params *g, const void *xv, int iy, int32_t in_zp,
                   uint8_t *slot) {
  const int s = L->phases;
  if (s > 2) {
    fv_conv_repack_generic(L, g, xv, iy, in_zp, slot);
    return;
  }
  const int8_t *x = xv;
  const size_t in_plane = L->x_plane;
  const int8x16_t padv = vdupq_n_s8((int8_t)in_zp);
  for (int ph = 0; ph < s; ph++) {
    int q_lo, q_hi;
    fv_conv_phase_range(g, L, ph, &q_lo, &q_hi);
    const int ix0 = q_lo * s + ph - g->pad_left, n = q_hi - q_lo;
    for (int grp = 0; grp < L->groups; grp++) {
      uint8_t *plane = slot + ((size_t)ph * L->groups + grp) * L->plane_bytes;
      fv_conv_fill_edges(L, q_lo, q_hi, (uint8_t)in_zp, plane);
      if (n <= 0) continue;
      const int8_t *rows[4];
      for (int e = 0; e < 4; e++) {
        const int ic = grp * 4 + e;
        rows[e] = ic < g->in_c ? x + ic * in_plane + (size_t)(iy - L->x_row0) * g->in_w + ix0 : NULL;
      }
      int8_t *dst = (int8_t *)plane + (size_t)q_lo * 4;
      int i = 0;
      for (; i + 16 <= n && ix0 + s * (i + 16) <= g->in_w; i += 16) {
        int8x16x4_t v;
        for (int e = 0; e < 4; e++)
          v.val[e] = !rows[e] ? padv : s == 1 ? vld1q_s8(rows[e] + i) : vld2q_s8(rows[e] + 2 * i).val[0];
        vst4q_s8(dst + 4 * i, v);
      }
      for (; i < n; i++)
        for (int e = 0; e < 4; e++) dst[4 * i + e] = rows[e] ? rows[e][s * i] : (int8_t)in_zp;
    }
  }
}

static void run(const fv_conv_layout *L, const fv_conv2d_s8_params *p, const void *packed, const int8_t *x,
                int8_t *y, int oy0, int oy1, void *scratch) {
  const fv_conv2d_params *g = &p->geom;
  const fv_conv_header *h = packed;
  const fv_conv_chan *ch = (const fv_conv_chan *)(const void *)((const uint8_t *)packed + L->chan_off);
  const int8_t *wb = (const int8_t *)packed + L->w_off;
  fv_conv_ring ring;
  fv_conv_ring_init(&ring, L, scratch);
  memset(ring.base, (uint8_t)h->in_zp, L->slot_bytes);
  const size_t plane = L->y_plane, block_stride = (size_t)L->ksteps * NR * 4;
  const out_ctx o = {h->leaky, vdupq_n_s32(h->out_zp), vdupq_n_s32(h->out_min), vdupq_n_s32(h->out_max)};
  int8_t spill[TILE_NR * 8];  /* stores of padded channels land here */
  for (int oy = oy0; oy < oy1; oy++) {
    fv_conv_ring_row(&ring, L, g, x, oy, h->in_zp, repack);
    /* block-major: a block's weights stay in L1 while its tiles sweep the row */
    for (int c0 = 0; c0 < g->out_c; c0 += TILE_NR) {
      for (int ox0 = 0; ox0 < g->out_w; ox0 += 8) {
        const int n = g->out_w - ox0 < 8 ? g->out_w - ox0 : 8;
        const int b = c0 / NR, half = c0 % NR;
        int8_t *dst = y + plane * c0 + (size_t)(oy - L->y_row0) * g->out_w + ox0;
        size_t dst_plane = plane;
        if (c0 + TILE_NR > g->out_c) dst = spill, dst_plane = 8;
        tile(ring.base + (size_t)ox0 * 4, ring.offs, L->ksteps, wb + block_stride * b + 4 * half, ch + c0, &o, dst,
             dst_plane, n);
        if (dst == spill)
          for (int j = 0; c0 + j < g->out_c; j++)
            memcpy(y + plane * (c0 + j) + (size_t)(oy - L->y_row0) * g->out_w + ox0, spill + 8 * j, (size_t)n);
      }
    }
  }
}

fv_conv2d_s8_run_fn fv_conv2d_s8_neondot_kernel(void) { return run; }

#else
fv_conv2d_s8_run_fn fv_conv2d_s8_neondot_kernel(void) { return NULL; }
#endif
