"""make report: build/report/pareto.png, error (PSNR against the converged
reference) against time per 1280x720 frame, the Pareto front marked: top row
measured on this machine (128x128 x 56.25, 1 thread; baselines included),
bottom row the xr2 cost model (models only)."""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import OUT, TASKS, pareto

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

MARKERS = {"fp32": "o", "fp16": "s", "int8": "^", "mixed": "D"}
COLORS = {"rdae8": "#1f77b4", "rdae16": "#ff7f0e", "rdae32": "#2ca02c", "unet16": "#d62728", "deepfocus": "#9467bd",
          "multifocal": "#8c564b"}


def read_csv(path):
    import csv
    return list(csv.DictReader(open(path)))


def f(v):
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def panel(ax, rows, xkey, title, with_baselines):
    pts = []
    for r in rows:
        x, y = f(r.get(xkey)), f(r.get("psnr_db"))
        if x is None or y is None or x <= 0 or (r["kind"] == "baseline" and not with_baselines) or r["kind"] == "input":
            continue
        label = f"{r['method']} {r['precision']}" if r["kind"] == "model" else r["method"]
        pts.append((x, y, r, label))
        if r["kind"] == "model":
            ax.scatter(x, y, marker=MARKERS.get(r["precision"], "o"), color=COLORS.get(r["method"], "gray"), s=40, zorder=3)
        else:
            ax.scatter(x, y, marker="X", color="black", s=60, zorder=3)
    front = pareto([(p[0], p[1]) for p in pts])
    if front:
        xs, ys = [], []
        for k, i in enumerate(front):
            if k:
                xs.append(pts[i][0])
                ys.append(pts[front[k - 1]][1])
            xs.append(pts[i][0])
            ys.append(pts[i][1])
        ax.plot(xs, ys, "--", color="gray", lw=1, zorder=2, label="Pareto front")
        for i in front:
            ax.scatter(pts[i][0], pts[i][1], s=160, facecolors="none", edgecolors="black", zorder=4)
            ax.annotate(pts[i][3], (pts[i][0], pts[i][1]), textcoords="offset points", xytext=(6, 4), fontsize=7)
    for k, p in enumerate(pts):  # baselines off the front are labelled too
        if p[2]["kind"] == "baseline" and k not in front:
            ax.annotate(p[3], (p[0], p[1]), textcoords="offset points", xytext=(6, 4), fontsize=7)
    inp = [r for r in rows if r["kind"] == "input" and f(r.get("psnr_db")) is not None]
    for r in inp:
        ax.axhline(f(r["psnr_db"]), color="red", lw=0.8, ls=":", label=r["method"].replace("_", " "))
    ax.set_xscale("log")
    ax.set_xlabel("ms per 1280x720 frame (log)")
    ax.set_ylabel("PSNR dB vs converged reference")
    ax.set_title(title, fontsize=9)
    ax.grid(True, which="both", alpha=0.3)


def main():
    rows = read_csv(os.path.join(OUT, "report.csv"))
    tasks = [t for t in TASKS if any(r["task"] == t for r in rows)]
    fig, axes = plt.subplots(2, len(tasks), figsize=(6.5 * len(tasks), 9), squeeze=False)
    for j, task in enumerate(tasks):
        tr = [r for r in rows if r["task"] == task]
        ev = tr[0]["eval_set"]
        panel(axes[0][j], tr, "host_ms_720p", f"{task} ({ev}): this machine, 1 thread (~: fp16, baselines, 128x128 x 56.25)",
              True)
        panel(axes[1][j], tr, "cost_ms_xr2", f"{task} ({ev}): xr2 cost model, 1280x720, 4 cores", False)
    handles = [plt.Line2D([], [], marker=m, ls="", color="gray", label=p) for p, m in MARKERS.items()]
    handles += [plt.Line2D([], [], marker="o", ls="", color=c, label=n) for n, c in COLORS.items()]
    handles += [plt.Line2D([], [], marker="X", ls="", color="black", label="classical baseline"),
                plt.Line2D([], [], ls="--", color="gray", label="Pareto front"),
                plt.Line2D([], [], ls=":", color="red", label="input")]
    fig.legend(handles=handles, loc="lower center", ncol=6, fontsize=8)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    out = os.path.join(OUT, "pareto.png")
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
