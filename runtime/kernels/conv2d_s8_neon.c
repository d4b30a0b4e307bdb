/* int8 convolution, NEON without dot product (Cortex-A53, ARMv7 Cortex-A7/A15):
 * bit-exact with fv_conv2d_s8_ref.
 *
 * Pixel-vectorized: input rows are repacked as [phase][ic][column] int16
 * holding x - in_zp (padding 0, so the bias needs no correction); one k-step is
 * one input channel at one tap.  Weights are packed [oc/8][k-step][8] int16
 * (output channels zero-padded to 8) and used by lane: vmlal_lane_s16 adds
 * w[oc] * (x - zp) for 4 pixels into int32.  AArch64 tiles 8 pixels x 8
 * channels (16 accumulators, vmlal_laneq_s16); ARMv7, with 16 q registers,
 * 8 pixels x 4 channels, taking each half of the same blocks.  Requantization
 * is the reference's exactly: vmull_s32 to 64 bits, then vrshlq_s64 by -n,
 * which is (p + 2^(n-1)) >> n with ties toward +infinity, computed without
 * overflow. */
#include "conv2d_s8.h"

#if defined(__ARM_NEON)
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
/* 8 pixels x 8 channels.  x: first pixel in the ring; w: [ksteps][8]. */
static void tile(const uint8_t *x, const int32_t *offs, int ksteps, const int16_t *w, const fv_conv_chan *ch,
                 const out_ctx *o, int8_t *y, size_t plane, int n) {
#define INIT(j) int32x4_t a##j##0 = vdupq_n_s32(ch[j].bias), a##j##1 = a##j##0;
  INIT(0) INIT(1) INIT(2) INIT(3) INIT(4) INIT(5) INIT(6) INIT(7)
  for (int k = 0; k < ksteps; k++) {
    const int16x8_t xv = vld1q_s16((const int16_t *)(const void *)(x + offs[k]));
    const int16x4_t xl = vget_low_s16(xv);
    const int16x8_t wv = vld1q_s16(w + 8 * k);
#define MAC(j) a##j##0 = vmlal_laneq_s16(a##j##0, xl, wv, j), a##j##1 = vmlal_high_laneq_s16(a##j##1, xv, wv, j);
    MAC(0) MAC(1) MAC(2) MAC(3) MAC(4) MAC(5) MAC(6) MAC(7)
  }
#define STORE(j) store8(o, a##j##0, a##j##1, ch + j, y + plane * j, n);
  STORE(0) STORE(1) STORE(2) STORE(3) STORE(4) STORE(5) STORE(6) STORE(7)
#undef INIT
#undef MAC
#undef STORE
}
#define TILE_NR 8
#else
/* ARMv7: 8 pixels x 4 channels, channels c0..c0+3 of an 8-channel block. */
static void tile(const uint8_t *x, const int32_t *offs, int ksteps, const int16_t *w, const fv_conv_chan *ch,
                 const out_ctx *o, int8_t *y, size_t plane, int n) {
#define INIT(j) int32x4_t a##j##0 = vdupq_n_s32(ch[j].bias), a##j##1 = a##j##0;
  INIT(0) INIT(1) INIT(2) INIT(3)
  for (int k = 0; k < ksteps; k++) {
    const int16x8_t xv = vld1q_s16((const int16_t *)(const void *)(x + offs[k]));
    const int16x4_t xl = vget_low_s16(xv), xh = vget_high_s16(xv);
    const int16x4_t wv = vld1_s16(w + 8 * k);
#define MAC(j) a##j##0 = vmlal_lane_s16(a##j##0, xl, wv, j), a##j##1 = vmlal_lane_s16(a##j##1, xh, wv, j);
    MAC(0) MAC(1) MAC(2) MAC(3)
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
  const int16x8_t zp = vdupq_n_s16((int16_t)in_zp);
  for (int ph = 0; ph < s; ph++) {
    int q_lo, q_hi;
    fv_conv_phase_range(g, L, ph, &q_lo, &q_hi);
    const int ix0 = q_lo * s + ph - g->pad_left, n = q_hi - q_lo;
    for (int ic = 0; ic < g->in_c; ic++) {
      uint8_t *plane = slot + ((size_t)ph * L->groups + ic) * L->plane_bytes;
      fv_conv_fill_edges(L, q_lo, q_hi, 0, plane);
      if (n <= 0) continue;
      const int8_t *r = x + ic * in_plane + (size_t)(iy - L->x_row0) * g->in_w + ix0;
      int16_t *dst = (int16_t *)(void *)plane + q_lo;
      int i = 0;
      for (; i + 16 <= n && ix0 + s * (i + 16) <= g->in_w; i += 16) {
        const int8x16_t v = s == 1 ? vld1q_s8(r + i) : vld2q_s8(r + 2 * i).val[0];
        vst1q_s16(dst + i, vsubq_s16(vmovl_s8(vget_low_s8(v)), zp));
        vst1q_s16(dst + i + 8, vsubq_s16(vmovl_s8(vget_high_s8(v)), zp));
      }
      for (; i < n; i++) dst[i] = (int16_t)(r[s * i] - in_zp);
    }
  }
}

static void run(const fv_conv_layout *L, const fv_conv2d_s8_params *p, const void *packed, const int8_t *x,
                int8_t *y, int oy0, int oy1, void *scratch) {
  const fv_conv2d_params *g = &p->geom;
  const fv_conv_header *h = packed;
  const fv_conv_chan *ch = (const fv_conv_chan *)(const void *)((const uint8_t *)packed + L->chan_off);
  const int16_t *wb = (const int16_t *)(const void *)((const uint8_t *)packed + L->w_off);
  fv_conv_ring ring;
  fv_conv_ring_init(&ring, L, scratch);
  memset(ring.base, 0, L->slot_bytes);
  const size_t plane = L->y_plane, block_stride = (size_t)L->ksteps * NR;
  const out_ctx o = {h->leaky, vdupq_n_s32(h->out_zp), vdupq_n_s32(h->out_min), vdupq_n_s32(h->out_max)};
  int8_t spill[TILE_NR * 8];  /* stores of padded channels land here */
  for (int oy = oy0; oy < oy1; oy++) {
    fv_conv_ring_row(&ring, L, g, x, oy, h->in_zp, repack);
    /* block-major: a block's weights stay in L1 while its tiles sweep the row */
    for (int c0 = 0; c0 < g->out_c; c0 += TILE_NR) {
      for (int ox0 = 0; ox0 < g->out_w; ox0 += 8) {
        const int n = g->out_w - ox0;
        const int b = c0 / NR, half = c0 % NR;
        int8_t *dst = y + plane * c0 + (size_t)(oy - L->y_row0) * g->out_w + ox0;
        size_t dst_plane = plane;
        if (c0 + TILE_NR > g->out_c) {  /* partial tile: compute into spill, copy the real channels */
          dst = spill, dst_plane = 8;
        }
        tile(ring.base + (size_t)ox0 * 2, ring.offs, L->ksteps, wb + block_stride * b + half, ch + c0, &o, dst,
             dst_plane, n < 8 ? n : 8);
        if (dst == spill)
          for (int j = 0; c0 + j < g->out_c; j++)
            memcpy(y + plane * (c0 + j) + (size_t)(oy - L->y_row0) * g->out_w + ox0, spill + 8 * j, (size_t)(n < 8 ? n : 8));
      }
    }
  }
}

fv_conv2d_s8_run_fn fv_conv2d_s8_neon_kernel(void) { return run; }

#else
fv_conv2d_s8_run_fn fv_conv2d_s8_neon_kernel(void) { return NULL; }
#endif
