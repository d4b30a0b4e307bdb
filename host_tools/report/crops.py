"""make report: crops side by side, tone-mapped (the metrics' tone map) and
magnified 3x: the noisy input, the classical baselines, one model in every
precision, and the converged reference. build/report/crops_denoise.png
(last frame of seq_09003), crops_focus.png (view_09103, first focus) and
crops_display.png (stack_09201, first accommodation: retinal images)."""
import glob
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import OUT, ROOT, TASKS, load_results, read_exr, tonemap

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

CROP = 48
MODEL = {"denoise": os.environ.get("REPORT_CROP_MODEL", "rdae16"), "focus": "deepfocus", "display": "multifocal"}


def shown(entry, name):
    """The image a panel shows: the output frame, or for plane files its retinal image."""
    d = (entry.get("score") or {}).get("retinal") or entry["outputs"]
    return read_exr(os.path.join(ROOT, d, name), "color")


def window(ref):
    """The CROP x CROP window with the most detail (gradient energy) in the reference."""
    g = tonemap(ref).mean(axis=2)
    e = np.abs(np.diff(g, axis=0))[:, :-1] + np.abs(np.diff(g, axis=1))[:-1, :]
    c = np.pad(np.cumsum(np.cumsum(e, 0), 1), ((1, 0), (1, 0)))
    h, w = e.shape
    best, at = -1.0, (0, 0)
    for y in range(0, h - CROP + 1, 4):
        for x in range(0, w - CROP + 1, 4):
            s = c[y + CROP, x + CROP] - c[y, x + CROP] - c[y + CROP, x] + c[y, x]
            if s > best:
                best, at = s, (y, x)
    return at


def main():
    res = load_results()
    for task, t in TASKS.items():
        if task not in res["inputs"]:
            continue
        frames = sorted(glob.glob(t["eval"]))
        src = frames[-1] if task == "denoise" else frames[0]
        name = os.path.basename(src)
        ref = read_exr(src, "reference")
        y, x = window(ref)
        db = lambda s: f"\n{s['psnr_db']:.2f} dB" if s and s.get("psnr_db") is not None else ""
        panels = [(TASKS[task]["input_label"] + db(res.get("inputs_score", {}).get(task)), read_exr(src, "color"))]
        for b in t["baselines"]:
            e = res["baselines"].get(b, {})
            if "outputs" in e:
                panels.append((b + db(e.get("score")), shown(e, name)))
        m = MODEL[task]
        if not any(k.startswith(m + "_") for k in res["configs"]):  # not in this run: its first model of the task
            m = next((e["model"] for e in res["configs"].values() if e["task"] == task), m)
        for p in res["precisions"]:
            e = res["configs"].get(f"{m}_{p}", {})
            if "outputs" in e:
                panels.append((f"{m} {p}" + db(e.get("score")), shown(e, name)))
        panels.append(("reference (1024 spp)\n(PSNR: mean over the set)", ref))
        fig, axes = plt.subplots(1, len(panels), figsize=(2.2 * len(panels), 2.7))
        for ax, (lab, img) in zip(np.atleast_1d(axes), panels):
            crop = tonemap(img[y:y + CROP, x:x + CROP])
            ax.imshow(np.repeat(np.repeat(np.clip(crop, 0, 1), 3, 0), 3, 1), interpolation="nearest")
            ax.set_title(lab, fontsize=8)
            ax.axis("off")
        fig.suptitle(f"{res['tasks'][task]['eval']}/{name}, {CROP}x{CROP} at ({x}, {y}), x3", fontsize=9)
        fig.tight_layout()
        out = os.path.join(OUT, f"crops_{task}.png")
        fig.savefig(out, dpi=100)
        plt.close(fig)
        print(f"wrote {out}")


if __name__ == "__main__":
    main()
