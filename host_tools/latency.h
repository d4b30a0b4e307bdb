/* Latency of a model on a board, three ways (docs/profiling.md):
 *
 *   cost model   (codegen/board_cost.h) per layer, MACs and bytes (activations in and out, weights)
 *                against the board's compute rate and DRAM bandwidth:
 *                t = max(MACs / (cores x clock x MACs per cycle),
 *                        bytes / bandwidth)              a roofline, so a floor
 *   trace        what model_run_profile measured: a Chrome trace of frames
 *                (slices around model->run) with the layers nested in them
 *   budgets      budgets/budgets.txt, one versioned text file of
 *                `budget <model> <board> <WxH> <precision> <ms>` lines
 *
 * fovea profile (host_tools/cmd_profile.c) reads traces; fovea budget and
 * fovea select (host_tools/cmd_budget.c) use all three. */
#ifndef FV_HOST_LATENCY_H
#define FV_HOST_LATENCY_H

#include <stdint.h>

#include "../codegen/board_cost.h"

/* Costs MODEL at WxH in `precision` (int8, fp16, fp32, mixed; mixed needs
 * the .fvq's per-layer choice, int8 reads qparams only to check the file)
 * on board b with `cores` cores (<= 0: the board's).  Activation elements
 * are 1 byte int8, 2 fp16 (binary16 storage, as planned for the target), 4
 * fp32; graph inputs and outputs cross as float32. */
fv_status fv_cost_model_build(const char *model_path, const char *precision, const char *qparams, int64_t width,
                              int64_t height, const fv_board *b, int cores, fv_cost_model *m, fv_error *err);

/* ---- traces from model_run_profile -------------------------------------- */

typedef struct fv_trace_layer {
  char name[128], op[32];
  int step;
  long long macs;
  double median_ms, p99_ms, mean_ms, min_ms, max_ms;  /* over the frames kept */
  double typical_ms;            /* in the median frame: mean over the kept frames nearest the median frame */
} fv_trace_layer;

typedef struct fv_trace {
  char path[1024], model[128], precision[32];
  int frames_total, frames_skipped, num_frames;  /* num_frames = kept */
  double *frame_ms;              /* kept frames, in trace order */
  double frame_median_ms, frame_p99_ms, frame_min_ms, frame_max_ms;
  double layers_sum_ms;          /* sum over layers of their median */
  double typical_sum_ms;         /* sum over layers of typical_ms: the median frame's decomposition */
  int typical_frames;            /* frames typical_ms averages: the 20% (at least 1; with the frame count, of
                                  * the same parity, so both middle frames of an even count) nearest the median */
  double covered_median;         /* median over kept frames of (sum of that frame's layers) / frame */
  int num_layers;                /* by step; steps never seen are left out */
  fv_trace_layer *layers;
  int outside_events;            /* layer slices in no frame (ignored) */
  int frames_interrupted;        /* frames with a layer slice > 3x its median and > median + 0.5 ms */
  double excess_median_ms;       /* median over frames of (frame - layers_sum_ms) */
} fv_trace;

/* Reads a Chrome trace (JSON object with traceEvents, or a bare array):
 * frames are "X" slices of cat "frame", layers "X" slices with args.step,
 * each assigned to the frame containing it; skips the first frames_skip
 * frames.  Errors name the file (and byte/line for malformed JSON). */
fv_status fv_trace_load(const char *path, int frames_skip, fv_trace *t, fv_error *err);
void fv_trace_free(fv_trace *t);

/* Median and nearest-rank p99 of v[0..n) (sorted in place). */
double fv_median(double *v, int n);
double fv_p99(double *v, int n);

/* ---- budgets ------------------------------------------------------------ */

typedef struct fv_budget {
  char model[64], board[64], precision[16];
  int64_t width, height;
  double ms;
  int line;
} fv_budget;

typedef struct fv_budgets {
  char path[1024];
  int version;
  int num;
  fv_budget *items;
} fv_budgets;

/* Parses a budgets file: `#` comments and blank lines; `version 1` first;
 * then `budget MODEL BOARD WxH PRECISION MS` lines.  Any other key, a
 * missing field, a bad size, precision or number, or a duplicate: an error
 * "FILE:LINE: problem". */
fv_status fv_budgets_load(const char *path, fv_budgets *b, fv_error *err);
void fv_budgets_free(fv_budgets *b);
const fv_budget *fv_budgets_find(const fv_budgets *b, const char *model, const char *board, int64_t w, int64_t h,
                                 const char *precision);
/* The default budgets file: $FOVEA_BUDGETS, ./budgets/budgets.txt, then
 * budgets/budgets.txt in the directories above the running binary. */
fv_status fv_budgets_default_path(char *path, size_t size, fv_error *err);

#endif
