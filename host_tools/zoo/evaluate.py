"""Float quality of the zoo models on held-out data (metrics.py = host_tools/metrics.h).

  /usr/bin/python3 host_tools/zoo/evaluate.py [--denoise DIR ...] [--focus DIR ...] [--json OUT]

Defaults: denoisers on tests/data/denoise and data/eval, DeepFocus on
tests/data/focus and data/focus_eval (whichever exist).  Each denoiser runs
every 8-frame sequence from zero state at full frame size (128x128).
Prints a markdown table: per model, mean over sequences of the final frame's
RMSE / PSNR / SSIM, the mean PSNR over all frames and the temporal error
(mean over frames 1..7); the row 'input' is the 1 spp input itself and
'box base' the denoisers' fixed box-filtered base without any network.
"""
import argparse
import json
import os
import sys

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import data as D  # noqa: E402
import metrics as M  # noqa: E402
import models as Z  # noqa: E402
from train import run_sequence  # noqa: E402


def summarize(rows):
    return dict(final_rmse=float(np.mean([r["final"]["rmse"] for r in rows])),
                final_psnr=float(np.mean([r["final"]["psnr"] for r in rows])),
                final_ssim=float(np.mean([r["final"]["ssim"] for r in rows])),
                mean_psnr=float(np.mean([r["mean_psnr"] for r in rows])),
                temporal=float(np.mean([r["mean_temporal"] for r in rows])),
                n=len(rows))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--denoise", nargs="*", default=None)
    ap.add_argument("--focus", nargs="*", default=None)
    ap.add_argument("--models", nargs="*", default=list(Z.ZOO))
    ap.add_argument("--json", default=None)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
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
    for name in a.models:
        family = Z.ZOO[name][0]
        pt = os.path.join(Z.MODELS_DIR, name + ".pt")
        if not os.path.exists(pt):
            continue
        model = Z.load_zoo(name)
        trained = torch.load(pt, map_location="cpu").get("trained", "no")
        if family == "deepfocus":
            if not views:
                continue
            ps, rs, ss, pin, rin, bo, bi, bf = [], [], [], [], [], [], [], []
            with torch.no_grad():
                for v in views:
                    t = lambda x: torch.from_numpy(np.asarray(x, np.float32))[None]
                    out = model(t(v["color"]), t(v["depth"]), torch.full((1, 1, 1, 1), v["focus"]),
                                torch.full((1, 1, 1, 1), v["aperture"]))[0].numpy()
                    ps.append(M.psnr(out, v["reference"]))
                    # PSNR restricted to the pixels the defocus changes (tone-mapped
                    # reference and all-in-focus input differ by > 0.03 somewhere)
                    tr, tc, to = M.tonemap(v["reference"]), M.tonemap(v["color"]), M.tonemap(out)
                    mask = np.abs(tr - tc).max(0) > 0.03
                    if mask.any():
                        bo.append(10 * np.log10(1 / np.mean(((to - tr) ** 2)[:, mask])))
                        bi.append(10 * np.log10(1 / np.mean(((tc - tr) ** 2)[:, mask])))
                        bf.append(float(mask.mean()))
                    rs.append(M.rmse(out, v["reference"]))
                    ss.append(M.ssim(out, v["reference"]))
                    pin.append(M.psnr(v["color"], v["reference"]))
                    rin.append(M.rmse(v["color"], v["reference"]))
            result["models"][name] = dict(rmse=float(np.mean(rs)), psnr=float(np.mean(ps)),
                                          ssim=float(np.mean(ss)), input_rmse=float(np.mean(rin)),
                                          input_psnr=float(np.mean(pin)), n=len(views), trained=trained,
                                          blurred_psnr=float(np.mean(bo)), input_blurred_psnr=float(np.mean(bi)),
                                          blurred_fraction=float(np.mean(bf)))
        else:
            if not seqs:
                continue
            rows = []
            with torch.no_grad():
                for s in seqs:
                    b = {k: torch.from_numpy(v[:, None]) for k, v in s.items()}
                    out = run_sequence(model, b)[:, 0].numpy()
                    rows.append(M.sequence_metrics(out, s["reference"]))
            result["models"][name] = summarize(rows)
            result["models"][name]["trained"] = trained
            result["models"][name]["per_sequence_final_psnr"] = [r["final"]["psnr"] for r in rows]
    print("| model | final RMSE | final PSNR dB | final SSIM | mean PSNR dB | temporal |")
    print("|---|---|---|---|---|---|")
    for name, r in result["models"].items():
        if "final_psnr" in r:
            print(f"| {name} | {r['final_rmse']:.4f} | {r['final_psnr']:.2f} | {r['final_ssim']:.4f} | "
                  f"{r['mean_psnr']:.2f} | {r['temporal']:.4f} |")
    for name, r in result["models"].items():
        if "psnr" in r:
            print(f"\n| | RMSE | PSNR dB | SSIM | PSNR dB, blurred pixels ({100 * r['blurred_fraction']:.1f}%) |\n"
                  f"|---|---|---|---|---|\n"
                  f"| {name} | {r['rmse']:.4f} | {r['psnr']:.2f} | {r['ssim']:.4f} | {r['blurred_psnr']:.2f} |\n"
                  f"| input (all-in-focus) | {r['input_rmse']:.4f} | {r['input_psnr']:.2f} | | "
                  f"{r['input_blurred_psnr']:.2f} |")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
