/* XNNPACK (Debian libxnnpack-dev, git 2022-02-16: the old create/setup/run operator API)
 * convolution timings, NHWC, batch 1.
 *
 *   xnn_conv [--reps N] [--threads 1,2] [--prec qs8,qc8,f32,f16] [--size WxH]
 *            [--single C,C,...] [--layers conv_shapes.txt] [--layer-reps N]
 *
 * --single C: one 3x3 conv C->C, pad 1, stride 1, at --size (default 1280x720).
 * --layers F: the zoo models' Conv layers as dumped by bench/peers/conv_shapes.py; for
 *   each model all its layers are created, then each repeat runs them one after another
 *   and the sum is one "conv layers only" frame.  Nothing between the layers (no
 *   activation, pooling, resize, concat or requantization beyond what the conv does).
 *
 * Precisions: qs8 = int8 activations and weights, per-tensor weight scale; qc8 = int8
 * with per-output-channel weight scales; f32; f16 (skipped where XNNPACK has no f16
 * kernels for this CPU).  Data are random: the timing of these kernels does not depend
 * on values.  1 thread runs on the calling thread (no pool); N > 1 uses a pthreadpool.
 *
 * Output, one CSV sample row per timed repeat (bench/run.sh collects them):
 *   S,<section>,<model>,xnnpack,<prec>,<threads>,-,<ms>,<GMAC in that time>
 * section = xnn-conv (model = conv3x3-C) or xnn-layers (model = zoo name);
 * "X,..." rows say what was skipped and why; a summary goes to stderr.
 */
#define _GNU_SOURCE
#include <math.h>
#include <pthreadpool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <xnnpack.h>

static double now_s(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + t.tv_nsec * 1e-9;
}

static uint64_t rng = 0x9e3779b97f4a7c15ull;
static uint32_t rnd(void) {
    rng ^= rng << 13, rng ^= rng >> 7, rng ^= rng << 17;
    return (uint32_t)(rng >> 16);
}
static float frnd(void) { return (rnd() & 0xffffff) / 16777216.0f * 2 - 1; }   /* [-1, 1) */

static uint16_t f2h(float f) {   /* round to nearest half (values here are small, normal) */
    uint32_t x;
    memcpy(&x, &f, 4);
    uint32_t s = (x >> 16) & 0x8000, e = (x >> 23) & 0xff, m = x & 0x7fffff;
    if (e < 113) return (uint16_t)s;   /* flush tiny values to zero */
    return (uint16_t)(s | ((e - 112) << 10) | ((m + 0x1000) >> 13));
}

struct layer {
    char model[64], node[128];
    unsigned cin, cout, kh, kw, sh, sw, ph, pw, group, hin, win, hout, wout;
    double macs;
};

enum prec { P_QS8, P_QC8, P_F32, P_F16, P_N };
static const char *prec_name[P_N] = {"qs8", "qc8", "f32", "f16"};
static const size_t prec_bytes[P_N] = {1, 1, 4, 2};

/* create one conv operator; returns the xnn status */
static enum xnn_status create(const struct layer *L, enum prec p, xnn_operator_t *op) {
    size_t cin_g = L->cin / L->group, cout_g = L->cout / L->group;
    size_t nw = (size_t)L->cout * L->kh * L->kw * cin_g;
    enum xnn_status st;
    if (p == P_QS8 || p == P_QC8) {
        int8_t *w = malloc(nw);
        int32_t *b = malloc(L->cout * sizeof *b);
        float *ks = malloc(L->cout * sizeof *ks);
        for (size_t i = 0; i < nw; i++) w[i] = (int8_t)(rnd() % 255 - 127);
        for (unsigned i = 0; i < L->cout; i++) b[i] = (int32_t)(rnd() % 2001) - 1000, ks[i] = 0.004f + 0.004f * (i % 7);
        if (p == P_QS8)
            st = xnn_create_convolution2d_nhwc_qs8(L->ph, L->pw, L->ph, L->pw, L->kh, L->kw, L->sh, L->sw, 1, 1,
                                                   L->group, cin_g, cout_g, L->cin, L->cout, 0, 0.02f, 0.01f, w,
                                                   b, 0, 0.05f, -128, 127, 0, op);
        else
            st = xnn_create_convolution2d_nhwc_qc8(L->ph, L->pw, L->ph, L->pw, L->kh, L->kw, L->sh, L->sw, 1, 1,
                                                   L->group, cin_g, cout_g, L->cin, L->cout, 0, 0.02f, ks, w, b,
                                                   0, 0.05f, -128, 127, 0, op);
        free(w), free(b), free(ks);
    } else if (p == P_F32) {
        float *w = malloc(nw * 4), *b = malloc(L->cout * 4);
        for (size_t i = 0; i < nw; i++) w[i] = frnd() * 0.1f;
        for (unsigned i = 0; i < L->cout; i++) b[i] = frnd() * 0.1f;
        st = xnn_create_convolution2d_nhwc_f32(L->ph, L->pw, L->ph, L->pw, L->kh, L->kw, L->sh, L->sw, 1, 1,
                                               L->group, cin_g, cout_g, L->cin, L->cout, w, b, -INFINITY,
                                               INFINITY, 0, op);
        free(w), free(b);
    } else {
        uint16_t *w = malloc(nw * 2), *b = malloc(L->cout * 2);
        for (size_t i = 0; i < nw; i++) w[i] = f2h(frnd() * 0.1f);
        for (unsigned i = 0; i < L->cout; i++) b[i] = f2h(frnd() * 0.1f);
        st = xnn_create_convolution2d_nhwc_f16(L->ph, L->pw, L->ph, L->pw, L->kh, L->kw, L->sh, L->sw, 1, 1,
                                               L->group, cin_g, cout_g, L->cin, L->cout, w, b, -65504.0f,
                                               65504.0f, 0, op);
        free(w), free(b);
    }
    return st;
}

static enum xnn_status setup(xnn_operator_t op, const struct layer *L, enum prec p, void *in, void *out,
                             pthreadpool_t pool) {
    switch (p) {
    case P_QS8: return xnn_setup_convolution2d_nhwc_qs8(op, 1, L->hin, L->win, in, out, pool);
    case P_QC8: return xnn_setup_convolution2d_nhwc_qc8(op, 1, L->hin, L->win, in, out, pool);
    case P_F32: return xnn_setup_convolution2d_nhwc_f32(op, 1, L->hin, L->win, in, out, pool);
    default: return xnn_setup_convolution2d_nhwc_f16(op, 1, L->hin, L->win, in, out, pool);
    }
}

static int cmpd(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* time a group of layers (one frame = all of them once) for each thread count */
static void bench_group(const char *section, const char *model, struct layer *L, int n, enum prec p,
                        const int *threads, int nthr, int reps) {
    xnn_operator_t *ops = calloc((size_t)n, sizeof *ops);
    size_t in_max = 0, out_max = 0;
    double gmac = 0;
    for (int i = 0; i < n; i++) {
        size_t a = (size_t)L[i].hin * L[i].win * L[i].cin * prec_bytes[p];
        size_t b = (size_t)L[i].hout * L[i].wout * L[i].cout * prec_bytes[p];
        in_max = a > in_max ? a : in_max, out_max = b > out_max ? b : out_max;
        gmac += L[i].macs * 1e-9;
        enum xnn_status st = create(&L[i], p, &ops[i]);
        if (st != xnn_status_success) {
            printf("X,%s,%s,xnnpack,%s,-,create failed: xnn_status %d%s\n", section, model, prec_name[p], st,
                   st == xnn_status_unsupported_hardware ? " (unsupported hardware)" : "");
            fprintf(stderr, "xnn: %s %s %s: create failed, xnn_status %d\n", section, model, prec_name[p], st);
            for (int j = 0; j < i; j++) xnn_delete_operator(ops[j]);
            free(ops);
            return;
        }
    }
    uint8_t *in = malloc(in_max + XNN_EXTRA_BYTES), *out = malloc(out_max + XNN_EXTRA_BYTES);
    for (size_t i = 0; i < in_max; i++) in[i] = (uint8_t)rnd();
    if (p == P_F32) for (size_t i = 0; i < in_max / 4; i++) ((float *)in)[i] = frnd();
    if (p == P_F16) for (size_t i = 0; i < in_max / 2; i++) ((uint16_t *)in)[i] = f2h(frnd());
    memset(out, 0, out_max);
    for (int ti = 0; ti < nthr; ti++) {
        int th = threads[ti];
        pthreadpool_t pool = th > 1 ? pthreadpool_create((size_t)th) : NULL;
        enum xnn_status st = xnn_status_success;
        for (int i = 0; i < n && st == xnn_status_success; i++) st = setup(ops[i], &L[i], p, in, out, pool);
        for (int i = 0; i < n && st == xnn_status_success; i++) st = xnn_run_operator(ops[i], pool); /* warm-up */
        if (st != xnn_status_success) {
            printf("X,%s,%s,xnnpack,%s,%d,setup/run failed: xnn_status %d\n", section, model, prec_name[p], th, st);
            fprintf(stderr, "xnn: %s %s %s %d thr: setup/run failed, xnn_status %d\n", section, model,
                    prec_name[p], th, st);
            if (pool) pthreadpool_destroy(pool);
            continue;
        }
        double *ms = calloc((size_t)reps, sizeof *ms);
        for (int r = 0; r < reps; r++) {
            double t0 = now_s();
            for (int i = 0; i < n; i++) xnn_run_operator(ops[i], pool);
            ms[r] = (now_s() - t0) * 1e3;
            printf("S,%s,%s,xnnpack,%s,%d,-,%.4f,%.6f\n", section, model, prec_name[p], th, ms[r], gmac);
        }
        fflush(stdout);
        qsort(ms, (size_t)reps, sizeof *ms, cmpd);
        fprintf(stderr, "xnn: %-10s %-12s %s %d thr: median %9.3f ms  %6.1f GMAC/s (%d layers, %.3f GMAC)\n",
                section, model, prec_name[p], th, ms[reps / 2], gmac / (ms[reps / 2] * 1e-3), n, gmac);
        free(ms);
        if (pool) pthreadpool_destroy(pool);
    }
    for (int i = 0; i < n; i++) xnn_delete_operator(ops[i]);
    free(ops), free(in), free(out);
}

static int parse_list(char *s, int *v, int max) {
    int n = 0;
    for (char *t = strtok(s, ","); t && n < max; t = strtok(NULL, ",")) v[n++] = atoi(t);
    return n;
}

int main(int argc, char **argv) {
    int reps = 5, layer_reps = -1, threads[8] = {1, 2}, nthr = 2, single[16], nsingle = 0;
    int use[P_N] = {1, 1, 1, 0};
    unsigned W = 1280, H = 720;
    const char *layers_path = NULL;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        char *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!v) goto usage;
        i++;
        if (!strcmp(a, "--reps")) reps = atoi(v);
        else if (!strcmp(a, "--layer-reps")) layer_reps = atoi(v);
        else if (!strcmp(a, "--threads")) nthr = parse_list(v, threads, 8);
        else if (!strcmp(a, "--single")) nsingle = parse_list(v, single, 16);
        else if (!strcmp(a, "--layers")) layers_path = v;
        else if (!strcmp(a, "--size")) { if (sscanf(v, "%ux%u", &W, &H) != 2) goto usage; }
        else if (!strcmp(a, "--prec")) {
            memset(use, 0, sizeof use);
            for (char *t = strtok(v, ","); t; t = strtok(NULL, ","))
                for (int p = 0; p < P_N; p++) if (!strcmp(t, prec_name[p])) use[p] = 1;
        } else goto usage;
    }
    if (reps < 1) reps = 1;
    if (layer_reps < 1) layer_reps = reps;
    if (xnn_initialize(NULL) != xnn_status_success) {
        fprintf(stderr, "xnn: xnn_initialize failed (CPU not supported?)\n");
        printf("X,xnn,-,xnnpack,-,-,xnn_initialize failed\n");
        return 1;
    }
    for (int s = 0; s < nsingle; s++) {
        unsigned c = (unsigned)single[s];
        struct layer L = {"", "", c, c, 3, 3, 1, 1, 1, 1, 1, H, W, H, W, (double)H * W * c * c * 9};
        char name[64];
        snprintf(name, sizeof name, "conv3x3-%u", c);
        for (int p = 0; p < P_N; p++)
            if (use[p]) bench_group("xnn-conv", name, &L, 1, (enum prec)p, threads, nthr, reps);
    }
    if (layers_path) {
        FILE *f = fopen(layers_path, "r");
        if (!f) { perror(layers_path); return 1; }
        struct layer *all = NULL;
        int n = 0, cap = 0;
        char line[512];
        while (fgets(line, sizeof line, f)) {
            if (line[0] == '#' || line[0] == '\n') continue;
            if (n == cap) all = realloc(all, (size_t)(cap = cap ? 2 * cap : 64) * sizeof *all);
            struct layer *L = &all[n];
            if (sscanf(line, "%63s %127s %u %u %u %u %u %u %u %u %u %u %u %u %u %lf", L->model, L->node, &L->cin,
                       &L->cout, &L->kh, &L->kw, &L->sh, &L->sw, &L->ph, &L->pw, &L->group, &L->hin, &L->win,
                       &L->hout, &L->wout, &L->macs) != 16) {
                fprintf(stderr, "xnn: %s: bad line: %s", layers_path, line);
                return 1;
            }
            n++;
        }
        fclose(f);
        for (int i = 0; i < n;) {   /* consecutive lines of one model form a group */
            int j = i;
            while (j < n && !strcmp(all[j].model, all[i].model)) j++;
            for (int p = 0; p < P_N; p++)
                if (use[p]) bench_group("xnn-layers", all[i].model, &all[i], j - i, (enum prec)p, threads, nthr,
                                        layer_reps);
            i = j;
        }
        free(all);
    }
    xnn_deinitialize();
    return 0;
usage:
    fprintf(stderr, "usage: xnn_conv [--reps N] [--layer-reps N] [--threads 1,2] [--prec qs8,qc8,f32,f16] "
                    "[--size WxH] [--single C,...] [--layers FILE]\n");
    return 2;
}
