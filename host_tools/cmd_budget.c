/* fovea budget: a model against its latency budget, from a measured trace or
 * from the board's cost model; fovea budget --calibrate-host: the cost model
 * against what this machine measured; fovea select: the cheapest model and
 * precision meeting an error budget, from make report's CSV
 * (docs/profiling.md, docs/report.md). */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "commands.h"
#include "latency.h"
#include "foveate_cost.h"
#include "io/atomic_file.h"

static const char *budget_usage =
    "usage: fovea budget MODEL.onnx --board B --size WxH --precision P [--qparams Q.fvq]\n"
    "                    [--trace TRACE.json [--frames-skip N]] [--budgets FILE] [--name NAME]\n"
    "                    [--cores N] [--top N] [--estimate] [--csv FILE]\n"
    "       fovea budget MODEL.onnx --calibrate-host --trace TRACE.json --size WxH --precision P [--qparams Q.fvq]\n"
    "                    [--cores N] [--csv FILE]\n"
    "  Checks MODEL against its line `budget NAME B WxH P MS` in the budgets file and exits 1 when\n"
    "  it is over, naming the layers that take the most time.\n"
    "  --trace T       the time is T's median frame (a model_run_profile trace taken on the board);\n"
    "                  without it, the board's cost model: per layer max(MACs / compute rate,\n"
    "                  bytes / DRAM bandwidth), summed (constants: codegen/board_cost.c)\n"
    "  --budgets FILE  default $FOVEA_BUDGETS, ./budgets/budgets.txt, then beside the binary\n"
    "  --name NAME     the model's name in the budgets file (default: MODEL's file name without .onnx)\n"
    "  --qparams Q     mixed: the per-layer int8/fp16 choice (required); int8: checked, not needed\n"
    "  --cores N       cores the cost model counts (default: the board's; --calibrate-host: 1, as\n"
    "                  model_run_profile is built with FV_THREADS 1)\n"
    "  --top N         layers listed (default 8)\n"
    "  --estimate      print the time only: no budget looked up, exit 0\n"
    "  --csv FILE      the per-layer table as CSV (atomically)\n"
    "  --calibrate-host  the cost model of board host (or --board) against the trace, layer by layer:\n"
    "                  measured, predicted, ratio, and per operator\n"
    "  --fovea-radius PX  cost a foveated frame (docs/foveation.md): the network on the window around a\n"
    "                  disc of PX pixels plus its halo, plus the periphery at 1/S (--periphery-scale S,\n"
    "                  default 4); the budget is checked against their sum\n"
    "  --foveated CONFIG  cost the rings of a foveated config (docs/foveation.md), one line per ring;\n"
    "                  --fovea-radius overrides its foveal radius; the budget is checked against the sum\n"
    "  Exit status: 0 within budget, 1 over it, 2 bad arguments or files.\n";

typedef struct ranked {
  int i;
  double ms;
} ranked;

static int by_ms(const void *a, const void *b) {
  const ranked *x = a, *y = b;
  if (x->ms != y->ms) return x->ms > y->ms ? -1 : 1;
  return x->i - y->i;
}

static const char *prec_label(int p) { return p == FV_COST_S8 ? "int8" : p == FV_COST_F16 ? "fp16" : "fp32"; }

/* The trace's layer for a cost-model layer: same step and name, else by name. */
static const fv_trace_layer *trace_layer(const fv_trace *t, const fv_cost_layer *l) {
  for (int i = 0; i < t->num_layers; i++)
    if (t->layers[i].step == l->step && !strcmp(t->layers[i].name, l->name)) return &t->layers[i];
  for (int i = 0; i < t->num_layers; i++)
    if (!strcmp(t->layers[i].name, l->name)) return &t->layers[i];
  return NULL;
}

static void csv_name(FILE *f, const char *s) {
  fputc('"', f);
  for (; *s; s++) {
    if (*s == '"') fputc('"', f);
    fputc(*s, f);
  }
  fputc('"', f);
}

static fv_status write_csv(const char *path, const fv_cost_model *m, const fv_trace *t, fv_error *err) {
  fv_atomic_file f;
  fv_status st = fv_atomic_open(&f, path, err);
  if (st) return st;
  fprintf(f.fp, "step,layer,op,precision,macs,bytes_in,bytes_out,bytes_w,compute_ms,memory_ms,predicted_ms,bound%s\n",
          t ? ",measured_ms,ratio" : "");
  for (int i = 0; i < m->num_layers; i++) {
    const fv_cost_layer *l = &m->layers[i];
    fprintf(f.fp, "%d,", l->step);
    csv_name(f.fp, l->name);
    fprintf(f.fp, ",%s,%s,%lld,%lld,%lld,%lld,%.6f,%.6f,%.6f,%s", l->op, prec_label(l->prec), (long long)l->macs,
            (long long)l->bytes_in, (long long)l->bytes_out, (long long)l->bytes_w, l->compute_ms, l->memory_ms, l->ms,
            l->ms <= 0 ? "-" : l->compute_ms >= l->memory_ms ? "compute" : "memory");
    if (t) {
      const fv_trace_layer *tl = trace_layer(t, l);
      if (tl) fprintf(f.fp, ",%.6f,%.4f", tl->median_ms, l->ms > 0 ? tl->median_ms / l->ms : 0.0);
      else fprintf(f.fp, ",,");
    }
    fputc('\n', f.fp);
  }
  fprintf(f.fp, "-1,total,total,%s,%lld,,,,%.6f,%.6f,%.6f,", m->precision, (long long)m->macs, m->compute_ms, m->memory_ms,
          m->ms);
  if (t) fprintf(f.fp, ",%.6f,%.4f", t->frame_median_ms, m->ms > 0 ? t->frame_median_ms / m->ms : 0.0);
  fputc('\n', f.fp);
  return fv_atomic_commit(&f, err);
}

static void print_consts(const fv_cost_model *m, const fv_board *b) {
  const fv_cost_consts *c = &m->consts;
  int prec = fv_cost_prec_of_name(m->precision);
  double mpc = prec == FV_COST_F16 && !b->fp16 ? c->macs_per_cycle[FV_COST_F32] : c->macs_per_cycle[prec];
  printf("cost model of %s (%s%s): %d core%s x %d MHz x %.0f %s MACs/cycle = %.1f GMAC/s; DRAM %.1f GB/s\n", b->name,
         c->core, c->known ? "" : ", not in the table", m->cores, m->cores == 1 ? "" : "s", b->clock_mhz, mpc,
         prec_label(prec), fv_cost_peak_gmacs(b, c, prec, m->cores), c->dram_gbs);
  double eff = prec >= 0 ? c->conv_efficiency[prec] : 0;
  if (eff > 0 && eff != 1)
    printf("  Conv layers at %.2f of that peak (fitted to this machine: bench/cost_check.sh)\n", eff);
}

/* --calibrate-host: prediction against measurement, per layer and per operator. */
static int calibrate_host(const fv_cost_model *m, const fv_board *b, const fv_trace *t, const char *csv) {
  print_consts(m, b);
  printf("trace: %s: %d frames (%d skipped), median frame %.3f ms\n\n", t->path, t->num_frames, t->frames_skipped,
         t->frame_median_ms);
  printf("%4s  %-34s %-12s %-5s %9s %11s %11s %-7s %9s %8s\n", "step", "layer", "op", "prec", "MMAC", "measured ms",
         "predicted", "bound", "meas/pred", "GMAC/s");
  double meas = 0, pred = 0;
  int missing = 0;
  for (int i = 0; i < m->num_layers; i++) {
    const fv_cost_layer *l = &m->layers[i];
    const fv_trace_layer *tl = trace_layer(t, l);
    if (!tl) {
      missing++;
      continue;
    }
    meas += tl->median_ms, pred += l->ms;
    printf("%4d  %-34.34s %-12.12s %-5s %9.2f %11.4f %11.4f %-7s", l->step, l->name, l->op, prec_label(l->prec),
           (double)l->macs * 1e-6, tl->median_ms, l->ms, l->ms <= 0 ? "-" : l->compute_ms >= l->memory_ms ? "compute" : "memory");
    if (l->ms > 0) printf(" %9.1f", tl->median_ms / l->ms);
    else printf(" %9s", "-");
    if (l->macs > 0 && tl->median_ms > 0) printf(" %8.2f\n", (double)l->macs / (tl->median_ms * 1e6));
    else printf(" %8s\n", "-");
  }
  printf("\nby operator (measured / predicted):\n");
  char seen[64][32];
  int num_seen = 0;
  for (int i = 0; i < m->num_layers && num_seen < 64; i++) {
    int k = 0;
    while (k < num_seen && strcmp(seen[k], m->layers[i].op)) k++;
    if (k < num_seen) continue;
    snprintf(seen[num_seen++], sizeof seen[0], "%s", m->layers[i].op);
    double ms = 0, ps = 0;
    long long macs = 0;
    int n = 0;
    for (int j = 0; j < m->num_layers; j++) {
      const fv_trace_layer *tl = trace_layer(t, &m->layers[j]);
      if (strcmp(m->layers[j].op, m->layers[i].op) || !tl) continue;
      ms += tl->median_ms, ps += m->layers[j].ms, macs += m->layers[j].macs, n++;
    }
    printf("  %-14s %3d layers  measured %10.3f ms  predicted %9.4f ms  ratio %8.1f", m->layers[i].op, n, ms, ps,
           ps > 0 ? ms / ps : 0.0);
    if (macs > 0 && ms > 0) printf("  %.2f GMAC/s measured", (double)macs / (ms * 1e6));
    printf("\n");
  }
  printf("\ntotal: measured %.3f ms (layer medians; median frame %.3f ms), predicted %.4f ms: measured/predicted %.1f\n",
         meas, t->frame_median_ms, pred, pred > 0 ? meas / pred : 0.0);
  if (missing) printf("%d cost-model layers are not in the trace\n", missing);
  fv_error err = {0};
  if (csv && write_csv(csv, m, t, &err)) {
    fprintf(stderr, "fovea budget: %s\n", err.msg);
    return 2;
  }
  return 0;
}

/* A foveated frame's cost (foveate_cost.c): one line per ring, and the
 * one-line sum of the window and a single network ring. */
static int foveated_cost(const char *model, const char *precision, const char *qparams, int64_t w, int64_t h,
                         const fv_board *board, int cores, const fv_fovea_opts *o, double full_ms, double *ms) {
  fv_foveated_costs c;
  fv_error err = {0};
  if (fv_foveated_cost(model, precision, qparams, (int)w, (int)h, board, cores, o, &c, &err)) {
    fprintf(stderr, "fovea budget: %s\n", err.msg);
    return 1;
  }
  *ms = c.total_ms;
  fv_foveated_cost_print(&c, full_ms);
  if (c.num_rings == 1 && c.rings[0].spec.kind == FV_RING_NETWORK)
    printf("foveated (radius %d px): fovea window %dx%d %.3f ms + periphery 1/%d (%dx%d) %.3f ms = %.3f ms; "
           "full frame %.3f ms (%.2fx)\n", c.radius, c.win_w, c.win_h, c.fovea_ms, c.rings[0].spec.scale, c.rings[0].w,
           c.rings[0].h, c.rings[0].ms, *ms, full_ms, full_ms > 0 ? *ms / full_ms : 0);
  return 0;
}

int fv_cmd_budget(int argc, char **argv) {
  const char *model = NULL, *board_name = NULL, *precision = NULL, *qparams = NULL, *trace_path = NULL, *budgets_path = NULL,
             *name = NULL, *csv = NULL;
  int64_t w = 1280, h = 720;
  int cores = 0, top = 8, estimate = 0, calibrate = 0, skip = 0, fovea_radius = 0, periph_scale = 4;
  const char *fovea_config = NULL;
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i];
    int v = i + 1 < argc;
    if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
      fputs(budget_usage, stdout);
      return 0;
    } else if (!strcmp(a, "--board") && v) board_name = argv[++i];
    else if (!strcmp(a, "--precision") && v) precision = argv[++i];
    else if (!strcmp(a, "--qparams") && v) qparams = argv[++i];
    else if (!strcmp(a, "--trace") && v) trace_path = argv[++i];
    else if (!strcmp(a, "--budgets") && v) budgets_path = argv[++i];
    else if (!strcmp(a, "--name") && v) name = argv[++i];
    else if (!strcmp(a, "--csv") && v) csv = argv[++i];
    else if (!strcmp(a, "--estimate")) estimate = 1;
    else if (!strcmp(a, "--foveated") && v) fovea_config = argv[++i];
    else if (!strcmp(a, "--calibrate-host")) calibrate = 1;
    else if (!strcmp(a, "--size") && v) {
      if (fv_parse_size(argv[++i], &w, &h)) {
        fprintf(stderr, "fovea budget: --size %s: expected WxH, e.g. 1280x720\n", argv[i]);
        return 2;
      }
    } else if ((!strcmp(a, "--fovea-radius") || !strcmp(a, "--periphery-scale")) && v) {
      if (fv_int_flag("budget", a, argv[++i], 1, 1 << 20, "pixels or a scale", !strcmp(a, "--fovea-radius") ? &fovea_radius : &periph_scale))
        return 2;
    } else if ((!strcmp(a, "--cores") || !strcmp(a, "--top") || !strcmp(a, "--frames-skip")) && v) {
      int *dst = !strcmp(a, "--cores") ? &cores : !strcmp(a, "--top") ? &top : &skip;
      if (fv_int_flag("budget", a, argv[++i], !strcmp(a, "--frames-skip") ? 0 : 1, 1 << 20, "a count", dst)) return 2;
    } else if (a[0] != '-' && !model) model = a;
    else {
      fprintf(stderr, "fovea budget: unexpected argument '%s'\n%s", a, budget_usage);
      return 2;
    }
  }
  if (!model || !precision || (!board_name && !calibrate)) {
    fputs(budget_usage, stderr);
    return 2;
  }
  if (calibrate && !trace_path) {
    fprintf(stderr, "fovea budget: --calibrate-host needs --trace TRACE.json (from model_run_profile on this machine)\n");
    return 2;
  }
  if (fv_cost_prec_of_name(precision) < 0 ||
      (strcmp(precision, "int8") && strcmp(precision, "fp16") && strcmp(precision, "fp32") && strcmp(precision, "mixed"))) {
    fprintf(stderr, "fovea budget: --precision %s: expected int8, fp16, fp32 or mixed\n", precision);
    return 2;
  }
  if (!board_name) board_name = "host";
  if (calibrate && !cores) cores = 1;
  fv_error err = {0};
  fv_board board;
  if (fv_board_load(board_name, &board, &err)) {
    fprintf(stderr, "fovea budget: %s\n", err.msg);
    return 2;
  }
  /* the budget first: a bad file fails before any work */
  fv_budgets budgets = {0};
  const fv_budget *bud = NULL;
  fv_cost_model m;
  memset(&m, 0, sizeof m);
  if (fv_cost_model_build(model, precision, qparams, w, h, &board, cores, &m, &err)) {
    fprintf(stderr, "fovea budget: %s\n", err.msg);
    return 2;
  }
  if (!name) name = m.model;
  int rc = 0;
  if (!estimate && !calibrate) {
    char path[4096];
    if (budgets_path) snprintf(path, sizeof path, "%s", budgets_path);
    else if (fv_budgets_default_path(path, sizeof path, &err)) {
      fprintf(stderr, "fovea budget: %s\n", err.msg);
      fv_cost_model_free(&m);
      return 2;
    }
    if (fv_budgets_load(path, &budgets, &err)) {
      fprintf(stderr, "fovea budget: %s\n", err.msg);
      fv_cost_model_free(&m);
      return 2;
    }
    bud = fv_budgets_find(&budgets, name, board.name, w, h, precision);
    if (!bud) {
      fprintf(stderr, "fovea budget: %s: no budget for '%s %s %lldx%lld %s' (add 'budget %s %s %lldx%lld %s MS')\n", path,
              name, board.name, (long long)w, (long long)h, precision, name, board.name, (long long)w, (long long)h,
              precision);
      fv_budgets_free(&budgets);
      fv_cost_model_free(&m);
      return 2;
    }
  }
  fv_trace t;
  memset(&t, 0, sizeof t);
  if (trace_path) {
    if (fv_trace_load(trace_path, skip, &t, &err)) {
      fprintf(stderr, "fovea budget: %s\n", err.msg);
      rc = 2;
      goto done;
    }
    if (t.precision[0] && strcmp(t.precision, precision)) {
      fprintf(stderr, "fovea budget: %s: the trace is %s, not %s\n", trace_path, t.precision, precision);
      rc = 2;
      goto done;
    }
    if (t.model[0] && strcmp(t.model, m.model)) {
      fprintf(stderr, "fovea budget: %s: the trace is of model %s, not %s\n", trace_path, t.model, m.model);
      rc = 2;
      goto done;
    }
    long long tm = 0;
    for (int i = 0; i < t.num_layers; i++) tm += t.layers[i].macs;
    if (tm != m.macs) {
      fprintf(stderr, "fovea budget: %s: the trace's layers do %lld MACs, %s at %lldx%lld does %lld: not this --size?\n",
              trace_path, tm, model, (long long)w, (long long)h, (long long)m.macs);
      rc = 2;
      goto done;
    }
  }
  if (calibrate) {
    rc = calibrate_host(&m, &board, &t, csv);
    goto done;
  }
  double ms = trace_path ? t.frame_median_ms : m.ms;
  if ((fovea_radius || fovea_config) && !trace_path) {
    fv_fovea_config c;
    fv_fovea_config_defaults(&c, 0);
    c.o.num_rings = 0;  /* --fovea-radius alone: one network ring at 1/S */
    if (fovea_config && fv_fovea_config_read(fovea_config, &c, &err)) {
      fprintf(stderr, "fovea budget: %s\n", err.msg);
      rc = 2;
      goto done;
    }
    if (fovea_radius) c.o.radius = fovea_radius;
    c.o.periph_scale = periph_scale;
    if (foveated_cost(model, precision, qparams, w, h, &board, cores, &c.o, m.ms, &ms)) {
      rc = 2;
      goto done;
    }
  }
  if (bud)
    printf("budget: %s on %s at %lldx%lld, %s: %.3f ms (%s:%d)\n", name, board.name, (long long)w, (long long)h, precision,
           bud->ms, budgets.path, bud->line);
  if (trace_path) {
    printf("measured: %s: median frame %.3f ms over %d frames (p99 %.3f ms; %d skipped), on the board itself\n",
           trace_path, t.frame_median_ms, t.num_frames, t.frame_p99_ms, t.frames_skipped);
    printf("cost model, for comparison: %.3f ms from the ", m.ms);
    print_consts(&m, &board);
  } else {
    printf("estimated: ");
    print_consts(&m, &board);
    printf("  %.3f GMAC and %.1f MB moved per frame: %.3f ms (compute-bound layers %.3f ms in %d, memory-bound %.3f ms "
           "in %d); a roofline: a floor for well-tuned kernels\n",
           (double)m.macs * 1e-9, (double)m.bytes * 1e-6, m.ms, m.compute_ms, m.compute_bound, m.memory_ms,
           m.memory_bound);
  }
  /* the layers by time */
  ranked *r = malloc(((size_t)m.num_layers + 1) * sizeof *r);
  if (!r) {
    fprintf(stderr, "fovea budget: out of memory\n");
    rc = 2;
    goto done;
  }
  int nr = 0;
  for (int i = 0; i < m.num_layers; i++) {
    const fv_trace_layer *tl = trace_path ? trace_layer(&t, &m.layers[i]) : NULL;
    if (trace_path && !tl) continue;
    r[nr].i = i, r[nr].ms = tl ? tl->median_ms : m.layers[i].ms;
    nr++;
  }
  qsort(r, (size_t)nr, sizeof *r, by_ms);
  double total = 0;
  for (int i = 0; i < nr; i++) total += r[i].ms;
  printf("\ntop layers by %s time:\n  %-36s %-12s %-5s %9s %10s %7s %s\n", trace_path ? "measured" : "estimated", "layer",
         "op", "prec", "MMAC", "ms", "share", trace_path ? "model ms" : "bound");
  for (int k = 0; k < nr && k < top; k++) {
    const fv_cost_layer *l = &m.layers[r[k].i];
    printf("  %-36.36s %-12.12s %-5s %9.1f %10.3f %6.1f%% ", l->name, l->op, prec_label(l->prec), (double)l->macs * 1e-6,
           r[k].ms, total > 0 ? 100.0 * r[k].ms / total : 0.0);
    if (trace_path) printf("%.3f\n", l->ms);
    else printf("%s\n", l->ms <= 0 ? "-" : l->compute_ms >= l->memory_ms ? "compute" : "memory");
  }
  if (estimate) {
    printf("\ntime: %.3f ms (%s)\n", ms, trace_path ? "measured" : "cost model");
  } else if (ms > bud->ms) {
    /* name the slowest layers until they account for the excess (at least three) */
    double over = ms - bud->ms, acc = 0;
    printf("\nOVER BUDGET: %.3f ms > %.3f ms (%.0f%% of the budget, %.3f ms over; %s); the layers that take the most:",
           ms, bud->ms, 100.0 * ms / bud->ms, over, trace_path ? "measured" : "cost model");
    for (int k = 0; k < nr && (k < 3 || acc < over) && k < 6; k++) {
      acc += r[k].ms;
      printf("%s %s (%.3f ms, %.0f%%)", k ? "," : "", m.layers[r[k].i].name, r[k].ms, total > 0 ? 100.0 * r[k].ms / total : 0.0);
    }
    printf("\n");
    rc = 1;
  } else {
    printf("\nwithin budget: %.3f ms <= %.3f ms (%.0f%% of the budget, %.3f ms to spare; %s)\n", ms, bud->ms,
           100.0 * ms / bud->ms, bud->ms - ms, trace_path ? "measured" : "cost model");
  }
  free(r);
  if (csv && write_csv(csv, &m, trace_path ? &t : NULL, &err)) {
    fprintf(stderr, "fovea budget: %s\n", err.msg);
    rc = 2;
  }
done:
  fv_trace_free(&t);
  fv_budgets_free(&budgets);
  fv_cost_model_free(&m);
  return rc;
}

/* ---- fovea select ------------------------------------------------------------- */

static const char *select_usage =
    "usage: fovea select --budget-psnr DB --board B [--report build/report/report.csv] [--task denoise|focus]\n"
    "                    [--metric psnr_db]\n"
    "  From make report's CSV (error on the evaluation set, cost-model time per board at 1280x720):\n"
    "  for each task (or --task), the cheapest model and precision on board B whose PSNR meets DB.\n"
    "  Rows of other kinds (baselines, the input) are listed for comparison, never chosen.\n"
    "  Exit status: 0 when every task asked has one, 1 when one has none, 2 bad arguments or files.\n";

#define SEL_MAX_COLS 64
#define SEL_MAX_ROWS 512

typedef struct sel_row {
  char kind[16], task[16], method[64], precision[16], eval[64], verdict[16];
  double psnr, ms, budget;
} sel_row;

/* Splits a CSV line in place (double-quoted fields with "" escapes). */
static int split_csv(char *line, char **f, int max) {
  int n = 0;
  char *p = line;
  for (;;) {
    if (n == max) return -1;
    char *out = p, *start = p;
    if (*p == '"') {
      p++;
      for (;;) {
        if (!*p) return -1;
        if (*p == '"' && p[1] == '"') *out++ = '"', p += 2;
        else if (*p == '"') {
          p++;
          break;
        } else *out++ = *p++;
      }
      if (*p && *p != ',') return -1;
    } else {
      while (*p && *p != ',') out++, p++;
    }
    char end = *p;
    *out = 0;
    f[n++] = start;
    if (!end) return n;
    p++;
  }
}

int fv_cmd_select(int argc, char **argv) {
  const char *report = "build/report/report.csv", *board = NULL, *task = NULL, *metric = "psnr_db";
  double need = NAN;
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i];
    int v = i + 1 < argc;
    if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
      fputs(select_usage, stdout);
      return 0;
    } else if (!strcmp(a, "--report") && v) report = argv[++i];
    else if (!strcmp(a, "--board") && v) board = argv[++i];
    else if (!strcmp(a, "--task") && v) task = argv[++i];
    else if (!strcmp(a, "--metric") && v) metric = argv[++i];
    else if (!strcmp(a, "--budget-psnr") && v) {
      if (fv_real_flag("select", a, argv[++i], 0, 1000, "a PSNR in dB", &need)) return 2;
    } else {
      fprintf(stderr, "fovea select: unexpected argument '%s'\n%s", a, select_usage);
      return 2;
    }
  }
  if (isnan(need) || !board) {
    fputs(select_usage, stderr);
    return 2;
  }
  FILE *f = fopen(report, "r");
  if (!f) {
    fprintf(stderr, "fovea select: %s: cannot read: %s (run make report first)\n", report, strerror(errno));
    return 2;
  }
  char cost_col[96], budget_col[96], verdict_col[96];
  snprintf(cost_col, sizeof cost_col, "cost_ms_%s", board);
  snprintf(budget_col, sizeof budget_col, "budget_ms_%s", board);
  snprintf(verdict_col, sizeof verdict_col, "budget_%s", board);
  static sel_row rows[SEL_MAX_ROWS];
  int nrows = 0, line_no = 0, ci[6] = {-1, -1, -1, -1, -1, -1}, c_cost = -1, c_metric = -1, c_budget = -1, c_verdict = -1, ncols = 0,
      rc = 0;
  static const char *const need_cols[] = {"kind", "task", "method", "precision", "eval_set"};
  char line[8192], boards[1024] = "";
  while (fgets(line, sizeof line, f)) {
    line_no++;
    size_t len = strlen(line);
    if (len && line[len - 1] != '\n' && !feof(f)) {
      fprintf(stderr, "fovea select: %s:%d: line too long\n", report, line_no);
      rc = 2;
      break;
    }
    while (len && (line[len - 1] == '\n' || line[len - 1] == '\r')) line[--len] = 0;
    if (!len) continue;
    char *fld[SEL_MAX_COLS];
    int n = split_csv(line, fld, SEL_MAX_COLS);
    if (n < 0) {
      fprintf(stderr, "fovea select: %s:%d: malformed CSV line\n", report, line_no);
      rc = 2;
      break;
    }
    if (line_no == 1) {
      ncols = n;
      for (int k = 0; k < n; k++) {
        for (int c = 0; c < 5; c++)
          if (!strcmp(fld[k], need_cols[c])) ci[c] = k;
        if (!strcmp(fld[k], cost_col)) c_cost = k;
        if (!strcmp(fld[k], budget_col)) c_budget = k;
        if (!strcmp(fld[k], verdict_col)) c_verdict = k;
        if (!strcmp(fld[k], metric)) c_metric = k;
        if (!strncmp(fld[k], "cost_ms_", 8) && strlen(boards) + strlen(fld[k]) + 2 < sizeof boards)
          strcat(strcat(boards, boards[0] ? " " : ""), fld[k] + 8);
      }
      for (int c = 0; c < 5; c++)
        if (ci[c] < 0) {
          fprintf(stderr, "fovea select: %s:1: no '%s' column: not a make report CSV\n", report, need_cols[c]);
          rc = 2;
        }
      if (!rc && c_metric < 0) {
        fprintf(stderr, "fovea select: %s:1: no '%s' column\n", report, metric);
        rc = 2;
      }
      if (!rc && c_cost < 0) {
        fprintf(stderr, "fovea select: %s:1: no %s column (boards in the report: %s)\n", report, cost_col,
                boards[0] ? boards : "none");
        rc = 2;
      }
      if (rc) break;
      continue;
    }
    if (n != ncols) {
      fprintf(stderr, "fovea select: %s:%d: %d fields, the header has %d\n", report, line_no, n, ncols);
      rc = 2;
      break;
    }
    if (nrows == SEL_MAX_ROWS) {
      fprintf(stderr, "fovea select: %s:%d: more than %d rows\n", report, line_no, SEL_MAX_ROWS);
      rc = 2;
      break;
    }
    sel_row *r = &rows[nrows];
    snprintf(r->kind, sizeof r->kind, "%s", fld[ci[0]]);
    snprintf(r->task, sizeof r->task, "%s", fld[ci[1]]);
    snprintf(r->method, sizeof r->method, "%s", fld[ci[2]]);
    snprintf(r->precision, sizeof r->precision, "%s", fld[ci[3]]);
    snprintf(r->eval, sizeof r->eval, "%s", fld[ci[4]]);
    char *e;
    r->psnr = strtod(fld[c_metric], &e);
    if (e == fld[c_metric] || *e) r->psnr = NAN;  /* not measured */
    r->ms = strtod(fld[c_cost], &e);
    if (e == fld[c_cost] || *e) r->ms = NAN;
    r->budget = NAN;
    r->verdict[0] = 0;
    if (c_budget >= 0) {
      r->budget = strtod(fld[c_budget], &e);
      if (e == fld[c_budget] || *e) r->budget = NAN;
    }
    if (c_verdict >= 0) snprintf(r->verdict, sizeof r->verdict, "%s", fld[c_verdict]);
    nrows++;
  }
  fclose(f);
  if (rc) return rc;
  if (!line_no) {
    fprintf(stderr, "fovea select: %s: empty file\n", report);
    return 2;
  }
  /* the tasks to answer */
  char tasks[8][16];
  int nt = 0;
  for (int i = 0; i < nrows && nt < 8; i++) {
    if (task && strcmp(rows[i].task, task)) continue;
    int k = 0;
    while (k < nt && strcmp(tasks[k], rows[i].task)) k++;
    if (k == nt) snprintf(tasks[nt++], sizeof tasks[0], "%s", rows[i].task);
  }
  if (!nt) {
    fprintf(stderr, "fovea select: %s: no rows%s%s\n", report, task ? " for task " : "", task ? task : "");
    return 2;
  }
  for (int k = 0; k < nt; k++) {
    int best = -1, second = -1, best_err = -1, nmodels = 0;
    const char *eval = "";
    for (int i = 0; i < nrows; i++) {
      const sel_row *r = &rows[i];
      if (strcmp(r->task, tasks[k]) || strcmp(r->kind, "model")) continue;
      nmodels++;
      eval = r->eval;
      if (!isnan(r->psnr) && (best_err < 0 || r->psnr > rows[best_err].psnr)) best_err = i;
      if (isnan(r->psnr) || isnan(r->ms) || r->psnr < need) continue;
      if (best < 0 || r->ms < rows[best].ms) second = best, best = i;
      else if (second < 0 || r->ms < rows[second].ms) second = i;
    }
    printf("%s on %s, %s >= %.2f dB on %s (%s, cost model at 1280x720):\n", tasks[k], board, metric, need, eval, report);
    if (best < 0) {
      printf("  none of the %d model/precision rows meets it", nmodels);
      if (best_err >= 0)
        printf(" (best: %s %s at %.2f dB)", rows[best_err].method, rows[best_err].precision, rows[best_err].psnr);
      printf("\n");
      rc = 1;
    } else {
      printf("  %s %s: %.2f dB, %.3f ms on %s", rows[best].method, rows[best].precision, rows[best].psnr, rows[best].ms,
             board);
      if (!isnan(rows[best].budget))
        printf(" (latency budget %.3f ms: %s)", rows[best].budget, rows[best].ms <= rows[best].budget ? "within" : "over");
      printf("\n");
      if (second >= 0)
        printf("  next: %s %s: %.2f dB, %.3f ms\n", rows[second].method, rows[second].precision, rows[second].psnr,
               rows[second].ms);
      /* the cheapest that also keeps its latency budget, where the report has budgets */
      int within = -1, budgets = 0;
      for (int i = 0; i < nrows; i++) {
        const sel_row *r = &rows[i];
        if (strcmp(r->task, tasks[k]) || strcmp(r->kind, "model") || isnan(r->psnr) || isnan(r->ms) || r->psnr < need)
          continue;
        budgets += !isnan(r->budget);
        if (!isnan(r->budget) && r->ms <= r->budget && (within < 0 || r->ms < rows[within].ms)) within = i;
      }
      if (within >= 0 && within != best)
        printf("  within its latency budget too: %s %s (%.2f dB, %.3f ms of %.3f)\n", rows[within].method,
               rows[within].precision, rows[within].psnr, rows[within].ms, rows[within].budget);
      else if (within < 0 && budgets)
        printf("  none that meets %.2f dB is within its latency budget on %s\n", need, board);
    }
    for (int i = 0; i < nrows; i++)
      if (!strcmp(rows[i].task, tasks[k]) && strcmp(rows[i].kind, "model"))
        printf("  (%s %s: %.2f dB%s)\n", rows[i].kind, rows[i].method, rows[i].psnr, rows[i].psnr >= need ? ", meets it" : "");
  }
  return rc;
}
