"""The host cost model checked against measurement, per layer class (docs/profiling.md,
"The cost model, checked").

    /usr/bin/python3 host_tools/report/cost_check.py CAL.csv[:MODEL.onnx] ... [--md OUT.md]
        [--recalibrate] [--write]

Each CAL.csv is what `fovea budget MODEL --calibrate-host --trace T --csv CAL.csv`
writes: per layer the cost model's prediction for board host on 1 core and the
trace's median.  MODEL.onnx (default: models/<name>.onnx, the name being the csv's
first word before '_') gives the Conv kernels and widths.  Prints one row per layer
class: the median and range of measured / predicted over its layers, and how many.

--recalibrate prints the host constants this measurement implies (refit() says how),
--write puts them into codegen/board_cost.c's host row.  The MACs per cycle stay the
register peaks (bench/peak), which `fovea profile` divides by for %peak: what a Conv
sustains goes into the row's Conv efficiencies instead.
Only the standard library and onnx (python3-onnx)."""
import argparse
import csv
import math
import os
import re
import statistics
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
COST_MODEL_C = os.path.join(ROOT, "codegen", "board_cost.c")
OFF = 1.5   # a class median outside [1/OFF, OFF] is "off"

ELEMENTWISE = {"Add", "Sub", "Mul", "Div", "Max", "Min", "Mod", "Relu", "LeakyRelu", "Elu", "Tanh", "Sigmoid", "Clip",
               "Log", "Exp", "Abs", "Sqrt", "Neg", "Pow", "Floor", "BatchNormalization"}
POOL = {"MaxPool", "AveragePool"}
RESIZE = {"Resize", "Upsample"}
MOVE = {"Concat", "SpaceToDepth", "DepthToSpace", "Slice", "Pad", "Transpose", "fovea.Convert"}
CLASS_ORDER = ["conv 3x3 int8", "conv 3x3 fp16", "conv 3x3 fp32", "conv other", "elementwise", "pool", "resize",
               "concat / data movement", "input stage"]


def conv_shapes(onnx_path):
    """node name -> (kh, kw, cin, cout, group) for every Conv of the model."""
    import onnx
    m = onnx.load(onnx_path)
    inits = {t.name: list(t.dims) for t in m.graph.initializer}
    inputs = {i.name for i in m.graph.input}
    out = {}
    for n in m.graph.node:
        if n.op_type != "Conv" or len(n.input) < 2 or n.input[1] not in inits:
            continue
        co, ci, kh, kw = inits[n.input[1]]
        g = next((a.i for a in n.attribute if a.name == "group"), 1)
        out[n.name] = (kh, kw, ci * g, co, g)
    return out, inputs


def width_bucket(c):
    return "<=8" if c <= 8 else "9-16" if c <= 16 else "17-32" if c <= 32 else ">32"


def layer_class(row, convs, graph_inputs):
    op, name, prec = row["op"], row["layer"], row["precision"]
    if op == "Conv":
        s = convs.get(name)
        if s and s[0] == 3 and s[1] == 3 and s[4] == 1:
            return f"conv 3x3 {prec}", f"{width_bucket(max(s[2], s[3]))} ch"
        return "conv other", f"{s[0]}x{s[1]}, group {s[4]}" if s else "?"
    if op == "fovea.Sanitize" or op == "fovea.Convert" and name.rsplit(".", 1)[0] in graph_inputs:
        return "input stage", ""
    if op in ELEMENTWISE:
        return "elementwise", ""
    if op in POOL:
        return "pool", ""
    if op in RESIZE:
        return "resize", ""
    if op in MOVE:
        return "concat / data movement", ""
    return "other", op


def read(specs):
    """[(model, precision, [row + class])] from CAL.csv[:MODEL.onnx] arguments."""
    runs = []
    for spec in specs:
        path, _, onnx_path = spec.partition(":")
        base = os.path.basename(path)
        model = base.split("_")[0]
        onnx_path = onnx_path or os.path.join(ROOT, "models", model + ".onnx")
        convs, inputs = conv_shapes(onnx_path)
        rows = [r for r in csv.DictReader(open(path)) if r["step"] != "-1"]
        for r in rows:
            r["class"], r["sub"] = layer_class(r, convs, inputs)
        prec = next((p for p in ("int8", "mixed", "fp16", "fp32") if f"_{p}" in base), "?")
        runs.append((model, prec, rows))
    return runs


def ratios(rows, pred=None):
    """measured / predicted of the layers with both (pred: a function overriding the prediction)."""
    out = []
    for r in rows:
        if not r.get("measured_ms"):
            continue
        p = pred(r) if pred else float(r["predicted_ms"])
        if p > 0 and float(r["measured_ms"]) > 0:
            out.append(float(r["measured_ms"]) / p)
    return out


def class_table(runs, pred=None):
    """[(class, n, median, lo, hi)] pooled over every run's layers."""
    by = {}
    for _m, _p, rows in runs:
        for r in rows:
            by.setdefault(r["class"], []).append(r)
    table = []
    for c in CLASS_ORDER + sorted(set(by) - set(CLASS_ORDER)):
        rs = ratios(by.get(c, []), pred)
        if rs:
            table.append((c, len(rs), statistics.median(rs), min(rs), max(rs)))
    return table


def conv_width_table(runs):
    by = {}
    for _m, _p, rows in runs:
        for r in rows:
            if r["class"].startswith("conv 3x3"):
                by.setdefault((r["class"], r["sub"]), []).append(r)
    out = []
    order = ["<=8", "9-16", "17-32", ">32"]
    for k in sorted(by, key=lambda k: (k[0], order.index(k[1].split()[0]) if k[1].split()[0] in order else 9)):
        rs = ratios(by[k])
        if rs:
            out.append((f"{k[0]}, {k[1]}", len(rs), statistics.median(rs), min(rs), max(rs)))
    return out


HOST_ROW = re.compile(r'\{"host", \{"[^"]*", \{[0-9., ]+\}, [0-9]+, (?P<gbs>[0-9.]+), 1, '
                      r'\{(?P<e8>[0-9.]+), (?P<e16>[0-9.]+), (?P<e32>[0-9.]+)\}\}\},')
PREC_KEY = {"int8": "e8", "fp16": "e16", "fp32": "e32"}


def host_consts():
    """(source, match, {'gbs', 'int8', 'fp16', 'fp32'}) of board_cost.c's host row."""
    src = open(COST_MODEL_C).read()
    m = HOST_ROW.search(src)
    if not m:
        raise SystemExit(f"cost_check: {COST_MODEL_C}: no host row of the expected form")
    return src, m, {"gbs": float(m.group("gbs")), **{p: float(m.group(k)) for p, k in PREC_KEY.items()}}


def rescaled(old, new):
    """The prediction the cost model would make with the constants `new` instead of `old`
    (compute scales with 1 / Conv efficiency, memory with 1 / bandwidth)."""
    def pred(r):
        comp = float(r["compute_ms"])
        if r["op"] == "Conv" and r["precision"] in PREC_KEY:
            comp *= old[r["precision"]] / new[r["precision"]]
        return max(comp, float(r["memory_ms"]) * old["gbs"] / new["gbs"])
    return pred


def refit(runs):
    """New host constants from this measurement:
      Conv efficiency (per precision): old / median ratio of its compute-bound 3x3 Convs;
      DRAM: the bandwidth that minimises the sum over the non-Conv classes of
        |log(class median)| (on a 1 GB/s grid, old/10 .. old*10): robust to one class
        far off (a slow kernel is the code's problem, not the constant's).  One
        bandwidth serves every memory-bound class, so the spread between those
        classes is left, and reported.
    Returns (old, new, worst non-Conv class median with new)."""
    _src, _m, old = host_consts()
    new = dict(old)
    for prec in PREC_KEY:
        rows = [r for _mo, _p, rs in runs for r in rs if r["class"] == f"conv 3x3 {prec}" and r["bound"] == "compute"]
        rs = ratios(rows)
        if len(rs) >= 3:
            new[prec] = round(min(1.0, old[prec] / statistics.median(rs)), 3)
    classes = [c for c in CLASS_ORDER if not c.startswith("conv")]
    best = None
    for cand in range(max(1, int(old["gbs"] / 10)), int(old["gbs"] * 10) + 1):
        trial = dict(new, gbs=float(cand))
        meds = [med for c, _n, med, _lo, _hi in class_table(runs, rescaled(old, trial)) if c in classes]
        if not meds:
            break
        cost = sum(abs(math.log(v)) for v in meds)
        if best is None or cost < best[1] - 1e-9:
            best = (cand, cost, max(meds, key=lambda v: abs(math.log(v))))
    if best:
        new["gbs"] = float(best[0])
    return old, new, best[2] if best else None


def write_host(new):
    src, m, _old = host_consts()
    row = m.group(0)
    fixed = (row[:m.start("gbs") - m.start(0)] + f"{new['gbs']:.1f}, 1, {{{new['int8']:g}, {new['fp16']:g}, "
             f"{new['fp32']:g}}}}}}},")
    with open(COST_MODEL_C + ".tmp", "w") as f:
        f.write(src.replace(row, fixed))
    os.replace(COST_MODEL_C + ".tmp", COST_MODEL_C)


def fmt_table(title, table):
    lines = [title, "", "| layer class | layers | median measured / predicted | range | within 1.5x |",
             "|---|---:|---:|---|---|"]
    for c, n, med, lo, hi in table:
        ok = "yes" if 1 / OFF <= med <= OFF else "**no**"
        lines.append(f"| {c} | {n} | {med:.2f} | {lo:.2f} - {hi:.2f} | {ok} |")
    return lines


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("csvs", nargs="+")
    ap.add_argument("--md")
    ap.add_argument("--recalibrate", action="store_true")
    ap.add_argument("--write", action="store_true", help="with --recalibrate: edit codegen/board_cost.c's host row")
    a = ap.parse_args()
    runs = read(a.csvs)
    lines = [f"Runs: {', '.join(f'{m} {p} ({len(r)} layers)' for m, p, r in runs)}.", ""]
    lines += fmt_table("By layer class (board host, 1 core; measured = the layer's median over the trace's frames):",
                       class_table(runs))
    lines += [""] + fmt_table("3x3 convolutions by width (max of input and output channels):", conv_width_table(runs))
    if a.recalibrate:
        old, new, worst = refit(runs)
        fmt = lambda c: (f"dram_gbs {c['gbs']:g}, Conv efficiency int8 {c['int8']:g} / fp16 {c['fp16']:g} / "
                         f"fp32 {c['fp32']:g}")
        lines += ["", f"Recalibration from these runs: host {fmt(old)} -> {fmt(new)}"
                      + (f" (worst non-Conv class median then {worst:.2f})" if worst else ""), ""]
        lines += fmt_table("By layer class with the refitted constants:", class_table(runs, rescaled(old, new)))
        if a.write and new != old:
            write_host(new)
            lines += ["", f"wrote them into {os.path.relpath(COST_MODEL_C, ROOT)}'s host row (rebuild fovea)"]
    text = "\n".join(lines) + "\n"
    if a.md:
        with open(a.md + ".tmp", "w") as f:
            f.write(text)
        os.replace(a.md + ".tmp", a.md)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
