/* A hand-written stand-in for a generated model, so fovea-board runs end to
 * end before `fovea compile` exists: luma of the RGB input (BT.601 weights),
 * then a 3x3 box filter with clamp-to-edge.  Float, fixed operation order, so
 * the board (aarch64) and the host (x86-64) produce the same bits when built
 * with -ffp-contract=off.  Implements the contract in include/fovea/model.h. */
#include <stddef.h>

#include "fovea/model.h"

#define TOY_H 180  /* vivid's smallest webcam size, 320x180 */
#define TOY_W 320

static const fv_model_io toy_inputs[] = {{"color", {1, 3, TOY_H, TOY_W}, "color.R,color.G,color.B", 0}};
static const fv_model_io toy_outputs[] = {{"luma_box3", {1, 1, TOY_H, TOY_W}, NULL, 0}};

typedef struct toy_ctx {
  float *luma;  /* TOY_H x TOY_W, in the arena */
} toy_ctx;

static int toy_init(void *context, void *arena, void *state) {
  (void)state;
  ((toy_ctx *)context)->luma = arena;
  return 0;
}

static void toy_reset(void *context) { (void)context; /* stateless */ }

static int clampi(int v, int lo, int hi) { return v < lo ? lo : v > hi ? hi : v; }

static int toy_run(void *context, const float *const *inputs, float *const *outputs) {
  float *luma = ((toy_ctx *)context)->luma, *out = outputs[0];
  const float *r = inputs[0], *g = r + TOY_H * TOY_W, *b = g + TOY_H * TOY_W;
  for (int i = 0; i < TOY_H * TOY_W; i++) luma[i] = 0.299f * r[i] + 0.587f * g[i] + 0.114f * b[i];
  for (int y = 0; y < TOY_H; y++)
    for (int x = 0; x < TOY_W; x++) {
      float sum = 0.0f;
      for (int dy = -1; dy <= 1; dy++)
        for (int dx = -1; dx <= 1; dx++) sum += luma[clampi(y + dy, 0, TOY_H - 1) * TOY_W + clampi(x + dx, 0, TOY_W - 1)];
      out[y * TOY_W + x] = sum * (1.0f / 9.0f);
    }
  return 0;
}

const fv_model fv_compiled_model = {
    .name = "toy-box3",
    .precision = "fp32",
    .num_inputs = 1,
    .num_outputs = 1,
    .inputs = toy_inputs,
    .outputs = toy_outputs,
    .context_size = sizeof(toy_ctx),
    .arena_size = TOY_H * TOY_W * sizeof(float),
    .state_size = 0,
    .align = 16,
    .init = toy_init,
    .reset = toy_reset,
    .run = toy_run,
};
