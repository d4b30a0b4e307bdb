/* fovea compile: its flags go through the one compile pipeline
 * (host_tools/pipeline.c); with --plan, the schedule, memory plan and tile
 * plan it made, as fv_print_plan prints them; without, the code it generates
 * (host_tools/generate.c). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../codegen/planner.h"
#include "commands.h"
#include "generate.h"
#include "pipeline.h"

static void shape_str(const fv_tensor *t, char *buf, size_t size) {
  size_t len = 0;
  buf[0] = 0;
  for (int i = 0; i < t->rank && len < size; i++)
    len += (size_t)snprintf(buf + len, size - len, "%s%lld", i ? "x" : "", (long long)t->dims[i]);
}

/* 1536 -> "1.5 KiB": for the summary columns; maps keep exact bytes. */
static const char *human(int64_t v, char *buf, size_t size) {
  if (v < 0) snprintf(buf, size, "-");
  else if (v < 1024) snprintf(buf, size, "%lld B", (long long)v);
  else if (v < 1024 * 1024) snprintf(buf, size, "%.1f KiB", (double)v / 1024.0);
  else snprintf(buf, size, "%.2f MiB", (double)v / (1024.0 * 1024.0));
  return buf;
}

static const char *precision_name(int act_bytes) {
  return act_bytes == 1 ? "int8" : act_bytes == 2 ? "fp16" : act_bytes == 4 ? "fp32" : "mixed";
}

static const char *kind_name(fv_tile_kind k) {
  switch (k) {
  case FV_TILE_BAND: return "band";
  case FV_TILE_FULL_IN: return "whole in";
  case FV_TILE_FULL_OUT: return "whole out";
  case FV_TILE_BOTH: return "band+whole";
  }
  return "?";
}

static double ratio(int64_t a, int64_t b) { return b > 0 ? (double)a / (double)b : 1.0; }

static void print_strategies(FILE *f, const fv_model_plan *mp) {
  const fv_mem_plan *u = &mp->untiled, *t = &mp->tiled;
  fprintf(f, "\narena (%lld-byte alignment; ratio = arena / lower bound)\n", (long long)u->align);
  fprintf(f, "  %-18s %14s %7s %14s %7s\n", "strategy", "untiled", "ratio", "tiled", "ratio");
  for (int s = 0; s < FV_STRATEGY_COUNT; s++) {
    fprintf(f, "  %-18s", fv_strategy_name((fv_strategy)s));
    const fv_mem_plan *pl[2] = {u, t};
    for (int k = 0; k < 2; k++) {
      int64_t v = pl[k]->result.size[s];
      if (v < 0) fprintf(f, " %14s %7s", "-", "");
      else fprintf(f, " %14lld %6.3fx", (long long)v, ratio(v, pl[k]->lower_bound));
    }
    fputc('\n', f);
  }
  fprintf(f, "  %-18s %14lld %6.3fx %14lld %6.3fx   (%s / %s)\n", "best", (long long)u->arena_size,
          ratio(u->arena_size, u->lower_bound), (long long)t->arena_size, ratio(t->arena_size, t->lower_bound),
          fv_strategy_name(u->result.best), fv_strategy_name(t->result.best));
  fprintf(f, "  %-18s %14lld %7s %14lld\n", "lower bound", (long long)u->lower_bound, "", (long long)t->lower_bound);
  fprintf(f, "  %-18s %14d %7s %14d\n", "search evals", u->result.evals, "", t->result.evals);
  fprintf(f, "  %-18s %14.1f %7s %14.1f\n", "planning ms", u->result.ms, "", t->result.ms);
  fprintf(f, "  %-18s %14lld %7s %14lld\n", "state region", (long long)u->state_size, "", (long long)t->state_size);
  fprintf(f, "  %-18s %14lld %7s %14lld\n", "caller buffers", (long long)u->io_size, "", (long long)t->io_size);
}

static void print_map(FILE *f, const fv_graph *g, const fv_mem_plan *p) {
  fprintf(f, "\narena map (%s plan): %lld bytes, lower bound %lld, ratio %.3f; state %lld bytes\n",
          p->tiled ? "tiled" : "untiled", (long long)p->arena_size, (long long)p->lower_bound,
          ratio(p->arena_size, p->lower_bound), (long long)p->state_size);
  fprintf(f, "  %-4s %-34s %-6s %-6s %12s %12s %9s  %s\n", "buf", "tensor", "kind", "region", "offset", "bytes", "live",
          "note");
  /* by region, then offset */
  int *order = malloc(((size_t)p->num_bufs + 1) * sizeof *order);
  if (!order) return;
  for (int i = 0; i < p->num_bufs; i++) order[i] = i;
  for (int i = 1; i < p->num_bufs; i++) {
    int v = order[i], j = i;
    while (j > 0) {
      const fv_mem_buf *a = &p->bufs[order[j - 1]], *b = &p->bufs[v];
      if (a->region < b->region || (a->region == b->region && (a->offset < b->offset || (a->offset == b->offset && a->first <= b->first)))) break;
      order[j] = order[j - 1], j--;
    }
    order[j] = v;
  }
  static const char *const kinds[] = {"tensor", "band", "hold"}, *const regions[] = {"arena", "state", "caller"};
  for (int i = 0; i < p->num_bufs; i++) {
    const fv_mem_buf *b = &p->bufs[order[i]];
    char live[32], note[160] = "";
    snprintf(live, sizeof live, "%d-%d", b->first, b->last);
    size_t len = 0;
    if (b->kind == FV_BUF_BAND) len += (size_t)snprintf(note + len, sizeof note - len, "chain %d, %d rows; ", b->chain, b->rows);
    if (b->kind == FV_BUF_HOLD) len += (size_t)snprintf(note + len, sizeof note - len, "chain %d, %d state rows held; ", b->chain, b->rows);
    if (b->inplace_of >= 0 && len < sizeof note)
      len += (size_t)snprintf(note + len, sizeof note - len, "%s %s; ", b->region == FV_REGION_STATE ? "state slot of" : "in place of",
                              g->tensors[p->bufs[b->inplace_of].tensor].name);
    if (b->state_copy && len < sizeof note) len += (size_t)snprintf(note + len, sizeof note - len, "copied into its state slot at the end; ");
    if (b->hold >= 0 && len < sizeof note) len += (size_t)snprintf(note + len, sizeof note - len, "rows deferred via buf %d; ", b->hold);
    if (len >= 2 && len < sizeof note) note[len - 2] = 0;
    fprintf(f, "  %-4d %-34.34s %-6s %-6s %12lld %12lld %9s  %s\n", order[i], g->tensors[b->tensor].name, kinds[b->kind],
            regions[b->region], (long long)b->offset, (long long)b->bytes, live, note);
  }
  free(order);
}

static void print_tiles(FILE *f, const fv_graph *g, const fv_plan_config *c, const fv_model_plan *mp) {
  const fv_tile_plan *tp = &mp->tiles;
  char a[32], b[32], d[32];
  if (!c->board) {
    fprintf(f, "\ntile plan: none (no board)\n");
    return;
  }
  fprintf(f, "\ntile plan: %d chains; working set per band: half the L2 (%s), else half the L3 (%s); recompute cap %.0f%%\n",
          tp->num_chains, human(tp->budget, a, sizeof a), human(tp->budget_l3 > 0 ? tp->budget_l3 : -1, b, sizeof b),
          tp->max_recompute * 100.0);
  fprintf(f, "  %-5s %-9s %6s %5s %6s %5s %12s %4s %10s %12s %12s\n", "chain", "steps", "layers", "band", "bands", "halo",
          "working set", "fits", "recompute", "peak untiled", "peak tiled");
  for (int i = 0; i < tp->num_chains; i++) {
    const fv_tile_chain *ch = &tp->chains[i];
    char steps[32], rc[32];
    snprintf(steps, sizeof steps, "%d-%d", ch->first_step, ch->last_step);
    snprintf(rc, sizeof rc, "+%.1f%%", ch->macs ? 100.0 * (double)ch->extra_macs / (double)ch->macs : 0.0);
    fprintf(f, "  %-5d %-9s %6d %5d %6d %5d %12s %4s %10s %12s %12s\n", i, steps, ch->num_nodes, ch->band_rows,
            ch->num_bands, ch->halo, human(ch->working_set, a, sizeof a), ch->fits == 1 ? "L2" : ch->fits == 2 ? "L3" : "no", rc,
            human(mp->chain_peak_untiled[i], b, sizeof b), human(mp->chain_peak_tiled[i], d, sizeof d));
  }
  for (int i = 0; i < tp->num_chains; i++) {
    const fv_tile_chain *ch = &tp->chains[i];
    fprintf(f, "\n  chain %d: %d bands of %d rows (of %d); MACs %lld + %lld recomputed; band buffers %lld bytes\n", i,
            ch->num_bands, ch->band_rows, ch->ref_height, (long long)ch->macs, (long long)ch->extra_macs,
            (long long)ch->band_bytes);
    fprintf(f, "    layers:");
    for (int j = 0; j < ch->num_nodes; j++) fprintf(f, " %s", g->nodes[ch->nodes[j]].name);
    fprintf(f, "\n    %-34s %-10s %6s %6s %10s\n", "tensor", "kind", "height", "rows", "row bytes");
    for (int k = 0; k < ch->num_tensors; k++) {
      const fv_tile_tensor *tt = &ch->tensors[k];
      fprintf(f, "    %-34.34s %-10s %6d %6d %10lld\n", g->tensors[tt->tensor].name, kind_name(tt->kind), tt->height,
              tt->rows, (long long)tt->row_bytes);
    }
  }
}

void fv_print_plan(FILE *f, const fv_graph *g, const fv_plan_config *c, const fv_model_plan *mp) {
  const fv_mem_plan *p = &mp->tiled;
  char a[32], b[32];
  fprintf(f, "plan: %s, %s (graph inputs/outputs float32, %s)", g->path, precision_name(c->act_bytes),
          c->io_caller ? "in caller buffers" : "copied into the arena");
  if (c->board)
    fprintf(f, ", board %s (%s: %d cores, L1D %d KB, L2 %d KB, L3 %d KB)", c->board->name, c->board->desc,
            c->board->cores, c->board->l1d_kb, c->board->l2_kb, c->board->l3_kb);
  fprintf(f, "\n\nschedule: %d steps\n  %-4s %-36s %-22s %-18s %12s %5s\n", p->num_steps, "step", "node", "op", "output",
          "bytes", "chain");
  for (int s = 0; s < p->num_steps; s++) {
    const fv_node *n = &g->nodes[p->steps[s]];
    char op[64], shape[64], chain[16] = "-";
    snprintf(op, sizeof op, "%s%s%s", fv_op_name(n->op), n->act_name ? "+" : "", n->act_name ? fv_op_name(n->act_op) : "");
    int y = fv_graph_storage(g, n->outputs[0]);
    shape_str(&g->tensors[y], shape, sizeof shape);
    if (mp->tiles.node_chain && mp->tiles.node_chain[p->steps[s]] >= 0)
      snprintf(chain, sizeof chain, "%d", mp->tiles.node_chain[p->steps[s]]);
    fprintf(f, "  %4d %-36.36s %-22s %-18s %12lld %5s\n", s, n->name, op, shape,
            (long long)(fv_tensor_count(&g->tensors[y]) * mp->elem_size[y]), chain);
  }
  print_strategies(f, mp);
  print_map(f, g, p);
  print_tiles(f, g, c, mp);
  const fv_mem_plan *u = &mp->untiled;
  fprintf(f, "\nsummary: arena untiled %lld (%s) -> tiled %lld (%s), %.2fx smaller", (long long)u->arena_size,
          human(u->arena_size, a, sizeof a), (long long)p->arena_size, human(p->arena_size, b, sizeof b),
          ratio(u->arena_size, p->arena_size));
  fprintf(f, "; arena + state %lld -> %lld", (long long)(u->arena_size + u->state_size),
          (long long)(p->arena_size + p->state_size));
  fprintf(f, "; recompute +%.2f%% of %lld MACs\n",
          mp->tiles.total_macs ? 100.0 * (double)mp->tiles.extra_macs / (double)mp->tiles.total_macs : 0.0,
          (long long)mp->tiles.total_macs);
}

int fv_cmd_compile(int argc, char **argv) {
  fv_compile_opts o;
  int parsed = fv_compile_parse_args(argc, argv, &o);
  if (parsed) return parsed == 1 ? 0 : 2;
  if (!o.plan && o.foveated) return fv_compile_generate_foveated(&o);  /* host_tools/generate_foveated.c */
  if (!o.plan) return fv_compile_generate(&o);  /* host_tools/generate.c */
  fv_error err = {0};
  fv_compiled c;
  if (fv_compile_model(&o, &c, &err)) {
    fprintf(stderr, "fovea compile: %s\n", err.msg);
    fv_compiled_free(&c);
    return 1;
  }
  fv_print_plan(stdout, &c.model.graph, &c.cfg, &c.plan);
  fv_compiled_free(&c);
  return 0;
}
