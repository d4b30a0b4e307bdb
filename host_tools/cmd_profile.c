/* fovea profile: the per-layer table of a trace written by model_run_profile
 * (docs/profiling.md). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "commands.h"
#include "latency.h"
#include "io/atomic_file.h"

static const char *profile_usage =
    "usage: fovea profile TRACE.json [--board B] [--frames-skip N] [--cores N] [--sort step|time] [--top N]\n"
    "                     [--csv FILE]\n"
    "  Reads a Chrome trace from a generated model's model_run_profile (--profile TRACE.json): frames\n"
    "  are slices around model->run, layers nested in them. Prints per layer, over the frames kept:\n"
    "    median and p99 (nearest rank) time; in frame: the mean over the 20% of frames nearest the\n"
    "    median frame, and its share of the median frame; MACs, GMAC/s and the percent of the board's\n"
    "    peak: cores x clock x MACs/cycle of the trace's precision (cost-model constants,\n"
    "    codegen/board_cost.c; mixed uses the int8 rate)\n"
    "  then the median frame and, against it, the sum of the in-frame column and the sum of the\n"
    "  medians, with the gaps (docs/profiling.md).\n"
    "  --board B        board profile boards/B.mk for the peak (default host: traces are measured here)\n"
    "  --frames-skip N  leave out the first N frames (warm-up; default 0)\n"
    "  --cores N        peak over N cores (default: the board's; the generated code runs on one)\n"
    "  --sort time      layers by median time, slowest first (default: schedule order)\n"
    "  --top N          print only the N slowest layers (the table's totals still count all)\n"
    "  --csv FILE       also write the table as CSV (atomically)\n";

typedef struct row {
  const fv_trace_layer *l;
} row;

static int by_time(const void *a, const void *b) {
  const fv_trace_layer *x = ((const row *)a)->l, *y = ((const row *)b)->l;
  if (x->median_ms != y->median_ms) return x->median_ms > y->median_ms ? -1 : 1;
  return x->step - y->step;
}

static int by_step(const void *a, const void *b) { return ((const row *)a)->l->step - ((const row *)b)->l->step; }

static fv_status write_csv(const char *path, const fv_trace *t, double peak, fv_error *err) {
  fv_atomic_file f;
  fv_status st = fv_atomic_open(&f, path, err);
  if (st) return st;
  fprintf(f.fp, "step,layer,op,median_ms,p99_ms,mean_ms,min_ms,max_ms,frame_ms,share,macs,gmacs,pct_peak\n");
  for (int i = 0; i < t->num_layers; i++) {
    const fv_trace_layer *l = &t->layers[i];
    double g = l->median_ms > 0 ? (double)l->macs / (l->median_ms * 1e6) : 0.0;
    /* layer names are ONNX node names: no commas in the zoo, but quote them anyway */
    fprintf(f.fp, "%d,\"", l->step);
    for (const char *c = l->name; *c; c++) fprintf(f.fp, *c == '"' ? "\"\"" : "%c", *c);
    fprintf(f.fp, "\",%s,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%lld,%.4f,%.4f\n", l->op, l->median_ms, l->p99_ms, l->mean_ms,
            l->min_ms, l->max_ms, l->typical_ms, t->frame_median_ms > 0 ? l->typical_ms / t->frame_median_ms : 0.0, l->macs,
            g, peak > 0 ? 100.0 * g / peak : 0.0);
  }
  fprintf(f.fp, "-1,frame,frame,%.6f,%.6f,,%.6f,%.6f,%.6f,1,,,\n", t->frame_median_ms, t->frame_p99_ms, t->frame_min_ms,
          t->frame_max_ms, t->frame_median_ms);
  fprintf(f.fp, "-2,layers_sum,sum,%.6f,,,,,%.6f,%.6f,,,\n", t->layers_sum_ms, t->typical_sum_ms,
          t->frame_median_ms > 0 ? t->typical_sum_ms / t->frame_median_ms : 0.0);
  return fv_atomic_commit(&f, err);
}

int fv_cmd_profile(int argc, char **argv) {
  const char *path = NULL, *board_name = "host", *csv = NULL;
  int skip = 0, cores = 0, top = 0, sort_time = 0;
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i];
    int v = i + 1 < argc;
    if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
      fputs(profile_usage, stdout);
      return 0;
    } else if (!strcmp(a, "--board") && v) board_name = argv[++i];
    else if (!strcmp(a, "--csv") && v) csv = argv[++i];
    else if (!strcmp(a, "--frames-skip") && v) {
      if (fv_int_flag("profile", a, argv[++i], 0, 1 << 30, "a frame count", &skip)) return 2;
    } else if (!strcmp(a, "--cores") && v) {
      if (fv_int_flag("profile", a, argv[++i], 1, 1 << 30, "a core count", &cores)) return 2;
    } else if (!strcmp(a, "--top") && v) {
      if (fv_int_flag("profile", a, argv[++i], 1, 1 << 30, "a layer count", &top)) return 2;
    } else if (!strcmp(a, "--sort") && v) {
      i++;
      if (strcmp(argv[i], "time") && strcmp(argv[i], "step")) {
        fprintf(stderr, "fovea profile: --sort %s: expected step or time\n", argv[i]);
        return 2;
      }
      sort_time = !strcmp(argv[i], "time");
    } else if (a[0] != '-' && !path) path = a;
    else {
      fprintf(stderr, "fovea profile: unexpected argument '%s'\n%s", a, profile_usage);
      return 2;
    }
  }
  if (!path) {
    fputs(profile_usage, stderr);
    return 2;
  }
  fv_error err = {0};
  fv_board board;
  if (fv_board_load(board_name, &board, &err)) {
    fprintf(stderr, "fovea profile: %s\n", err.msg);
    return 1;
  }
  fv_trace t;
  if (fv_trace_load(path, skip, &t, &err)) {
    fprintf(stderr, "fovea profile: %s\n", err.msg);
    return 1;
  }
  fv_cost_consts c;
  fv_cost_consts_for(&board, &c);
  int prec = fv_cost_prec_of_name(t.precision);
  const char *prec_name = prec == FV_COST_S8 ? "int8" : prec == FV_COST_F16 ? "fp16" : "fp32";
  if (prec < 0) prec = FV_COST_F32;
  int nc = cores > 0 ? cores : board.cores;
  double peak = fv_cost_peak_gmacs(&board, &c, prec, nc);
  double mpc = prec == FV_COST_F16 && !board.fp16 ? c.macs_per_cycle[FV_COST_F32] : c.macs_per_cycle[prec];
  printf("profile: %s (model %s, precision %s): %d frames, %d skipped\n", path, t.model[0] ? t.model : "?",
         t.precision[0] ? t.precision : "?", t.num_frames, t.frames_skipped);
  printf("peak: %s on %s (%s%s): %d core%s x %d MHz x %.0f MACs/cycle = %.1f GMAC/s; cost-model constant "
         "(codegen/board_cost.c)%s\n",
         prec_name, board.name, c.core, c.known ? "" : ", not in the table", nc, nc == 1 ? "" : "s", board.clock_mhz, mpc,
         peak, !strcmp(t.precision, "mixed") ? "; mixed: the int8 rate" : "");
  row *rows = malloc(((size_t)t.num_layers + 1) * sizeof *rows);
  if (!rows) {
    fprintf(stderr, "fovea profile: out of memory\n");
    fv_trace_free(&t);
    return 1;
  }
  for (int i = 0; i < t.num_layers; i++) rows[i].l = &t.layers[i];
  /* --top: the slowest N, shown in the order asked for */
  int shown = t.num_layers;
  if (top && top < t.num_layers) {
    qsort(rows, (size_t)t.num_layers, sizeof *rows, by_time);
    shown = top;
  }
  qsort(rows, (size_t)shown, sizeof *rows, sort_time ? by_time : by_step);
  printf("\n%4s  %-36s %-14s %10s %10s %10s %7s %9s %8s %7s\n", "step", "layer", "op", "median ms", "p99 ms", "in frame",
         "share", "MMAC", "GMAC/s", "%peak");
  long long macs = 0;
  for (int i = 0; i < t.num_layers; i++) macs += t.layers[i].macs;
  for (int i = 0; i < shown; i++) {
    const fv_trace_layer *l = rows[i].l;
    double share = t.frame_median_ms > 0 ? 100.0 * l->typical_ms / t.frame_median_ms : 0.0;
    printf("%4d  %-36.36s %-14.14s %10.3f %10.3f %10.3f %6.1f%%", l->step, l->name, l->op, l->median_ms, l->p99_ms,
           l->typical_ms, share);
    if (l->macs > 0 && l->median_ms > 0) {
      double g = (double)l->macs / (l->median_ms * 1e6);
      printf(" %9.1f %8.2f %6.2f%%\n", (double)l->macs * 1e-6, g, 100.0 * g / peak);
    } else printf(" %9s %8s %7s\n", "-", "-", "-");
  }
  if (shown < t.num_layers) {
    double rest = 0, rest_t = 0;
    for (int i = shown; i < t.num_layers; i++) rest += rows[i].l->median_ms, rest_t += rows[i].l->typical_ms;
    printf("%4s  %-36s %-14s %10.3f %10s %10.3f %6.1f%%\n", "", "(the other layers)", "", rest, "", rest_t,
           t.frame_median_ms > 0 ? 100.0 * rest_t / t.frame_median_ms : 0.0);
  }
  double gap = t.frame_median_ms - t.typical_sum_ms;
  double gap_pct = t.frame_median_ms > 0 ? 100.0 * gap / t.frame_median_ms : 0.0;
  double mgap = t.frame_median_ms - t.layers_sum_ms;
  double mgap_pct = t.frame_median_ms > 0 ? 100.0 * mgap / t.frame_median_ms : 0.0;
  double whole = t.frame_median_ms > 0 ? (double)macs / (t.frame_median_ms * 1e6) : 0.0;
  printf("\nframe: median %.3f ms, p99 %.3f ms (min %.3f, max %.3f) over %d frames; %.3f GMAC/frame, %.2f GMAC/s, "
         "%.2f%% of peak\n",
         t.frame_median_ms, t.frame_p99_ms, t.frame_min_ms, t.frame_max_ms, t.num_frames, (double)macs * 1e-9, whole,
         peak > 0 ? 100.0 * whole / peak : 0.0);
  printf("layers: in frame (each layer's mean over the %d frame%s nearest the median frame) they sum to %.3f ms of the\n"
         "        median frame's %.3f ms: gap %.3f ms, %.2f%% (%s)\n",
         t.typical_frames, t.typical_frames == 1 ? "" : "s", t.typical_sum_ms, t.frame_median_ms, gap, gap_pct,
         gap_pct > 5.0 || gap_pct < -5.0 ? "OVER 5%" : "within 5%");
  printf("        per-layer medians sum to %.3f ms: gap %.3f ms, %.2f%% of the median frame (%s)\n", t.layers_sum_ms, mgap,
         mgap_pct, mgap_pct > 5.0 || mgap_pct < -5.0 ? "OVER 5%" : "within 5%");
  int over = mgap_pct > 5.0 || mgap_pct < -5.0;
  if (t.frames_interrupted && over)
    printf("        %d of %d frames have a layer slice over 3x its median (and +0.5 ms), a median %.3f ms per frame\n"
           "        above the layer medians: the process was interrupted (a busy or shared CPU), in a different\n"
           "        layer each time, so the medians leave it out and the frames keep it; the medians estimate the\n"
           "        uninterrupted frame. Rerun on a quiet machine or with shorter frames (smaller --size).\n",
           t.frames_interrupted, t.num_frames, t.excess_median_ms);
  else if (t.frames_interrupted)
    printf("        %d of %d frames have a layer slice over 3x its median (and +0.5 ms): interrupted\n",
           t.frames_interrupted, t.num_frames);
  if (t.outside_events) printf("        %d layer slices fall in no frame and are left out\n", t.outside_events);
  /* by operator */
  printf("by operator:");
  char seen[64][32];
  int num_seen = 0;
  for (int i = 0; i < t.num_layers && num_seen < 64; i++) {
    int k = 0;
    while (k < num_seen && strcmp(seen[k], t.layers[i].op)) k++;
    if (k < num_seen) continue;
    snprintf(seen[num_seen++], sizeof seen[0], "%s", t.layers[i].op);
    double s = 0;
    int n = 0;
    for (int j = 0; j < t.num_layers; j++)
      if (!strcmp(t.layers[j].op, t.layers[i].op)) s += t.layers[j].median_ms, n++;
    printf(" %s %.1f%% (%d)", t.layers[i].op, t.frame_median_ms > 0 ? 100.0 * s / t.frame_median_ms : 0.0, n);
  }
  printf("\n");
  int rc = 0;
  if (csv && write_csv(csv, &t, peak, &err)) {
    fprintf(stderr, "fovea profile: %s\n", err.msg);
    rc = 1;
  }
  free(rows);
  fv_trace_free(&t);
  return rc;
}
