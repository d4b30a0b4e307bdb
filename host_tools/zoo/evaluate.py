"""Float quality of the zoo models on held-out data (metrics.py = host_tools/metrics.h).

  /usr/bin/python3 host_tools/zoo/evaluate.py [--denoise DIR ...] [--focus DIR ...] [--json OUT]

Defaults: denoisers on tests/data/denoise and data/eval, DeepFocus on
tests/data/focus and data/focus_eval (whichever exist).  Each denoiser runs
every 8-frame sequence from zero state at full frame size (128x128).
Prints a markdown table: per model, mean over sequences of the final frame's
RMSE / PSNR / SSIM, the mean PSNR over all frames and the temporal error
(mean over frames 1..7); the row 'input' is the 1 spp input itself and
'box base' the denoisers' fixed box-filtered base without any network.
--baselines adds the C baselines (build/host/fovea baseline: atrous and svgf
for the sequences, gather for the focus views) under the same metrics, then
a per-sequence table of final frames and each model's final-frame RMSE and
PSNR against atrous.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import data as D  # noqa: E402
import metrics as M  # noqa: E402
import models as Z  # noqa: E402
from train import run_sequence  # noqa: E402

FOVEA = os.path.join(D.ROOT, "build", "host", "fovea")


def summarize(rows):
    return dict(final_rmse=float(np.mean([r["final"]["rmse"] for r in rows])),
                final_psnr=float(np.mean([r["final"]["psnr"] for r in rows])),
                final_ssim=float(np.mean([r["final"]["ssim"] for r in rows])),
                mean_psnr=float(np.mean([r["mean_psnr"] for r in rows])),
                temporal=float(np.mean([r["mean_temporal"] for r in rows])),
                n=len(rows))


def baseline_outputs(method, pattern, tmp):
    """`fovea baseline METHOD` on the files PATTERN matches, read back in sorted
    order as [N, 3, H, W] (its color layer)."""
    out = os.path.join(tmp, method)
    r = subprocess.run([FOVEA, "baseline", method, "--frames", pattern, "--out", out],
                       capture_output=True, text=True)
    if r.returncode:
        sys.exit(f"evaluate: fovea baseline {method} --frames {pattern}: {r.stderr.strip()}")
    files = sorted(os.path.join(out, f) for f in os.listdir(out))
    res = np.stack([D.layers(D.read_exr(f)[0], [("color", "RGB")], f)["color"] for f in files])
    for f in files:
        os.remove(f)
    return res


def sequence_rows(name, result, rows):
    result["models"][name] = summarize(rows)
    result["models"][name]["per_sequence_final_psnr"] = [r["final"]["psnr"] for r in rows]
    result["models"][name]["per_sequence_final_rmse"] = [r["final"]["rmse"] for r in rows]


def focus_summary(outs, views):
    """Means over the views, and the PSNR restricted to the pixels the defocus
    changes (tone-mapped reference and all-in-focus input differ by > 0.03 in
    some channel), for the outputs and for the input itself."""
    ps, rs, ss, pin, rin, bo, bi, bf = [], [], [], [], [], [], [], []
    for out, v in zip(outs, views):
        tr, tc, to = M.tonemap(v["reference"]), M.tonemap(v["color"]), M.tonemap(out)
        mask = np.abs(tr - tc).max(0) > 0.03
        if mask.any():
            bo.append(10 * np.log10(1 / np.mean(((to - tr) ** 2)[:, mask])))
            bi.append(10 * np.log10(1 / np.mean(((tc - tr) ** 2)[:, mask])))
            bf.append(float(mask.mean()))
        ps.append(M.psnr(out, v["reference"]))
        rs.append(M.rmse(out, v["reference"]))
        ss.append(M.ssim(out, v["reference"]))
        pin.append(M.psnr(v["color"], v["reference"]))
        rin.append(M.rmse(v["color"], v["reference"]))
    return dict(rmse=float(np.mean(rs)), psnr=float(np.mean(ps)), ssim=float(np.mean(ss)),
                input_rmse=float(np.mean(rin)), input_psnr=float(np.mean(pin)), n=len(views),
                blurred_psnr=float(np.mean(bo)), input_blurred_psnr=float(np.mean(bi)),
                blurred_fraction=float(np.mean(bf)), per_view_psnr=[float(p) for p in ps])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--denoise", nargs="*", default=None)
    ap.add_argument("--focus", nargs="*", default=None)
    ap.add_argument("--models", nargs="*", default=list(Z.SHIPPED))
    ap.add_argument("--json", default=None)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--baselines", action="store_true", help="also fovea baseline atrous/svgf/gather")
    ap.add_argument("--weights", nargs="*", default=[], metavar="NAME=FILE",
                    help="score NAME with FILE (an export's .pt or a train.py checkpoint) instead of models/NAME.pt")
    a = ap.parse_args()
    weights = dict(w.split("=", 1) for w in a.weights if "=" in w)
    if len(weights) != len(a.weights):
        sys.exit(f"evaluate: --weights {' '.join(a.weights)}: expected NAME=FILE")
    torch.set_num_threads(a.threads)
    droots = a.denoise if a.denoise is not None else [
        os.path.join(D.ROOT, "tests/data/denoise"), os.path.join(D.ROOT, "data/eval")]
    froots = a.focus if a.focus is not None else [
        os.path.join(D.ROOT, "tests/data/focus"), os.path.join(D.ROOT, "data/focus_eval")]
    seq_dirs = [d for r in droots for d in D.list_sequences(r)]
    view_files = [f for r in froots for f in D.list_focus_views(r)]
    seqs = [D.load_sequence(d, use_cache=False) for d in seq_dirs]
    views = [D.load_focus_view(f) for f in view_files]
    result = dict(denoise_sets=[os.path.relpath(d, D.ROOT) for d in seq_dirs],
                  focus_sets=[os.path.relpath(f, D.ROOT) for f in view_files], models={})
    print(f"{len(seqs)} denoising sequences, {len(views)} focus views")
    if seqs:
        result["models"]["input"] = summarize([M.sequence_metrics(s["color"], s["reference"]) for s in seqs])
        # the denoisers' fixed base alone (no network): exp(box_base) - 1, remodulated
        m0 = Z.build_zoo("rdae8")
        rows = []
        with torch.no_grad():
            for s in seqs:
                t = {k: torch.from_numpy(v) for k, v in s.items()}
                _, mod, irr = Z.denoise_features(t["color"], t["albedo"], t["normal"], t["depth"],
                                                 t["roughness"])
                base = Z.box_base(irr, t["depth"], m0.box3, m0.box1)
                rows.append(M.sequence_metrics(((torch.exp(base) - 1) * mod).numpy(), s["reference"]))
        result["models"]["box base"] = summarize(rows)
        if a.baselines:
            with tempfile.TemporaryDirectory() as tmp:
                for method in ["atrous", "svgf"]:
                    sequence_rows(method, result, [
                        M.sequence_metrics(baseline_outputs(method, os.path.join(d, "frame_*.exr"), tmp),
                                           s["reference"]) for d, s in zip(seq_dirs, seqs)])
    for name in a.models:
        family = Z.ZOO[name][0]
        pt = weights.get(name, os.path.join(Z.MODELS_DIR, name + ".pt"))
        if family == "multifocal":  # scored through the eye: train.evaluate_multifocal, docs/zoo.md
            continue
        if family == "lightfield":  # scored per view: train.evaluate_lightfield, docs/zoo.md
            continue
        if not os.path.exists(pt):
            continue
        model = Z.load_zoo(name, pt)
        blob = torch.load(pt, map_location="cpu")
        trained = blob.get("trained", f"step {blob.get('step')}" if "opt" in blob else "no")
        if family == "deepfocus":
            if not views:
                continue
            outs = []
            with torch.no_grad():
                for v in views:
                    t = lambda x: torch.from_numpy(np.asarray(x, np.float32))[None]
                    outs.append(model(t(v["color"]), t(v["depth"]), torch.full((1, 1, 1, 1), v["focus"]),
                                      torch.full((1, 1, 1, 1), v["aperture"]),
                                      torch.full((1, 1, 1, 1), v["focal_px"]))[0].numpy())
            result["models"][name] = dict(focus_summary(outs, views), trained=trained)
        else:
            if not seqs:
                continue
            rows = []
            with torch.no_grad():
                for s in seqs:
                    b = {k: torch.from_numpy(v[:, None]) for k, v in s.items()}
                    out = run_sequence(model, b)[:, 0].numpy()
                    rows.append(M.sequence_metrics(out, s["reference"]))
            sequence_rows(name, result, rows)
            result["models"][name]["trained"] = trained
    if a.baselines and views:
        with tempfile.TemporaryDirectory() as tmp:
            result["models"]["gather"] = focus_summary([baseline_outputs("gather", f, tmp)[0] for f in view_files],
                                                      views)
    print("| model | final RMSE | final PSNR dB | final SSIM | mean PSNR dB | temporal |")
    print("|---|---|---|---|---|---|")
    for name, r in result["models"].items():
        if "final_psnr" in r:
            print(f"| {name} | {r['final_rmse']:.4f} | {r['final_psnr']:.2f} | {r['final_ssim']:.4f} | "
                  f"{r['mean_psnr']:.2f} | {r['temporal']:.4f} |")
    focus = [(n, r) for n, r in result["models"].items() if "psnr" in r]
    if focus:
        r0 = focus[0][1]
        print(f"\n| | RMSE | PSNR dB | SSIM | PSNR dB, blurred pixels ({100 * r0['blurred_fraction']:.1f}%) |\n"
              f"|---|---|---|---|---|\n"
              f"| input (all-in-focus) | {r0['input_rmse']:.4f} | {r0['input_psnr']:.2f} | | "
              f"{r0['input_blurred_psnr']:.2f} |")
        for name, r in focus:
            print(f"| {name} | {r['rmse']:.4f} | {r['psnr']:.2f} | {r['ssim']:.4f} | {r['blurred_psnr']:.2f} |")
        print("\nPSNR dB per view:\n\n| file | " + " | ".join(n for n, _ in focus) + " |\n|---|" + "---|" * len(focus))
        for i, f in enumerate(view_files):
            print(f"| {os.path.basename(f)} | " + " | ".join(f"{r['per_view_psnr'][i]:.2f}" for _, r in focus) + " |")
    if a.baselines and seqs and "atrous" in result["models"]:
        names = [n for n, r in result["models"].items() if "per_sequence_final_psnr" in r]
        print("\nFinal frame per sequence, RMSE / PSNR dB:\n")
        print("| sequence | " + " | ".join(names) + " |")
        print("|---|" + "---|" * len(names))
        for i, d in enumerate(seq_dirs):
            print(f"| {os.path.basename(d)} | " + " | ".join(
                f"{result['models'][n]['per_sequence_final_rmse'][i]:.4f} / "
                f"{result['models'][n]['per_sequence_final_psnr'][i]:.2f}" for n in names) + " |")
        at = result["models"]["atrous"]
        print("\nAgainst atrous (final frames, means over sequences): RMSE change, PSNR change\n")
        for n in names:
            r = result["models"][n]
            print(f"  {n:10s} RMSE {100 * (r['final_rmse'] / at['final_rmse'] - 1):+6.1f}%  "
                  f"PSNR {r['final_psnr'] - at['final_psnr']:+6.2f} dB")
    if a.json:  # atomically: a temporary file, then a rename
        with open(a.json + ".tmp", "w") as f:
            json.dump(result, f, indent=1)
        os.replace(a.json + ".tmp", a.json)


if __name__ == "__main__":
    main()
