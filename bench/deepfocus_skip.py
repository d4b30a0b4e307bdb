"""DeepFocus int8 with bands skipped where the blur-reach gate is zero
(`fovea compile --skip-unblurred`, docs/foveation.md "DeepFocus tile skipping"):
CPU time per frame of a view defocused over <= 20% of its pixels against a
fully defocused view, same binary, same run; and whether the outputs are
bit-identical with the plain compile's (and with `fovea run`, --ref).

usage: deepfocus_skip.py FOVEA [--size WxH] [--rounds N] [--repeat N] [--ref]

Views (depth off the focus distance, 1.0, on part of the frame; the blur of
radius 12 px then reaches 10 px further, which is what the gate covers):
  full     every pixel
  stripe   the top rows, the gate over at most 20% of the rows
  stripe_mid  as many rows, from 1/4 down the frame
  square   a centred square, the gate over at most 20% of the pixels
  none     no pixel (the gate path and the tail only)
The .fvq is calibrated on the same views at 1/8 size.  CPU time per frame:
the process CPU (user + sys) of model_run --repeat R on one frame less that of
--repeat 1, over R - 1 (so reading and writing the .npy files cancel); the
median over rounds, views alternating within each round."""
import json
import os
import resource
import subprocess
import sys
import tempfile

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MODEL = os.path.join(ROOT, "models", "deepfocus.onnx")


def views(w, h):
    """name -> (inputs, fraction of pixels the float gate covers)."""
    rng = np.random.default_rng(5)
    color = rng.random((1, 3, h, w), dtype=np.float32)
    reach = 10  # rows and columns the gate extends past the defocused pixels
    masks = {"full": np.ones((h, w), bool), "none": np.zeros((h, w), bool)}
    stripe = np.zeros((h, w), bool)
    stripe[:max(0, int(0.2 * h) - reach)] = True
    masks["stripe"] = stripe
    mid = np.zeros((h, w), bool)  # the same rows, 1/4 down the frame: across a band boundary
    mid[h // 4 + reach:h // 4 + reach + stripe.sum(axis=0)[0]] = True
    masks["stripe_mid"] = mid
    side = int(np.sqrt(0.2 * w * h)) - 2 * reach
    sq = np.zeros((h, w), bool)
    sq[(h - side) // 2:(h - side) // 2 + side, (w - side) // 2:(w - side) // 2 + side] = True
    masks["square"] = sq
    out = {}
    for name in ["full", "stripe", "stripe_mid", "square", "none"]:
        depth = np.where(masks[name], 0.2, 1.0).astype(np.float32)[None, None]
        scalar = lambda v: np.full((1, 1, 1, 1), v, np.float32)
        inputs = {"color": color, "depth": depth, "focus": scalar(1.0), "aperture": scalar(0.05),
                  "focal_px": scalar(100.0)}
        out[name] = (inputs, gate_fraction(inputs))
    return out


def gate_fraction(x):
    """The float gate's cover: clip(2 * (reach - 0.25), 0, 1) > 0 (models.py DeepFocus.reach_gate)."""
    diop = 1.0 / np.maximum(x["depth"][0, 0].astype(np.float64), 0.05)
    coc = np.abs(diop - 1.0 / x["focus"].item()) * x["aperture"].item() * x["focal_px"].item() * 0.546875
    r = np.minimum(np.maximum(1.83 * coc, 0), 12.0)
    for _ in range(10):
        p = np.pad(r, 1, constant_values=-np.inf)
        m = np.max([p[i:i + r.shape[0], j:j + r.shape[1]] for i in range(3) for j in range(3)], axis=0)
        r = np.maximum(r, m - 1.0)
    return float(np.mean(r > 0.25))


def save(d, inputs):
    os.makedirs(d, exist_ok=True)
    for k, v in inputs.items():
        np.save(os.path.join(d, k + ".npy"), v)


def sh(cmd):
    return subprocess.run(cmd, check=True, capture_output=True, text=True).stdout


def cpu_of(cmd):
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    sh(cmd)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main():
    fovea, args = sys.argv[1], sys.argv[2:]
    opt = lambda name, default: args[args.index(name) + 1] if name in args else default
    w, h = map(int, opt("--size", "1280x720").split("x"))
    rounds, repeat = int(opt("--rounds", "3")), int(opt("--repeat", "9"))
    work = tempfile.mkdtemp(prefix="fv_dfskip_")
    vs = views(w, h)
    for name, (inputs, _) in views(w // 8, h // 8).items():
        save(os.path.join(work, "calib", name), inputs)
    for name, (inputs, _) in vs.items():
        save(os.path.join(work, "views", name), inputs)
    q = os.path.join(work, "q.fvq")
    sh([fovea, "calibrate", MODEL, "--frames", os.path.join(work, "calib", "*"), "-o", q])
    gen = {}
    for kind, extra in [("plain", []), ("skip", ["--skip-unblurred"])]:
        gen[kind] = os.path.join(work, "gen_" + kind)
        sh([fovea, "compile", MODEL, "--precision", "int8", "--qparams", q, "--size", f"{w}x{h}", *extra, "-o", gen[kind]])
        sh(["make", "-s", "-C", gen[kind], "model_run"] + (["model_run_profile"] if kind == "skip" else []))
    sha = sh(["sha256sum", MODEL]).split()[0][:12]
    print(f"deepfocus.onnx {sha}, int8, {w}x{h}, --board host, {rounds} rounds, model_run --repeat {repeat} less --repeat 1")
    frames = os.path.join(work, "views", "*")
    for kind in gen:
        sh([os.path.join(gen[kind], "model_run"), "--frames", frames, "--out", os.path.join(work, "out_" + kind)])
    same = {}
    for name in vs:
        a, b = (np.load(os.path.join(work, "out_" + k, name, "color_out.npy")) for k in ("plain", "skip"))
        same[name] = int(np.count_nonzero(a.view(np.uint32) != b.view(np.uint32)))
    if "--ref" in args:
        sh([fovea, "run", MODEL, "--precision", "int8", "--qparams", q, "--frames", frames, "--out", os.path.join(work, "ref")])
        for name in vs:
            a, b = (np.load(os.path.join(work, d, name, "color_out.npy")) for d in ("out_skip", "ref"))
            print(f"  {name}: skip vs fovea run: {int(np.count_nonzero(a.view(np.uint32) != b.view(np.uint32)))} values differ")
    bands = {}
    for name in vs:
        trace = os.path.join(work, f"trace_{name}.json")
        sh([os.path.join(gen["skip"], "model_run_profile"), "--frames", os.path.join(work, "views", name), "--out",
            os.path.join(work, "out_prof"), "--profile", trace])
        with open(trace) as f:
            ev = json.load(f)["traceEvents"]
        bands[name] = (sum(e.get("name") == "/outc/Conv" for e in ev), sum(e.get("name") == "/Clip_2" for e in ev))
    cpu = {(k, n): [] for k in gen for n in vs}
    for _ in range(rounds):
        for name in vs:
            for kind in gen:
                cmd = lambda r: [os.path.join(gen[kind], "model_run"), "--frames", os.path.join(work, "views", name),
                                 "--out", os.path.join(work, "out_t"), "--repeat", str(r)]
                t_many, t_one = cpu_of(cmd(repeat)), cpu_of(cmd(1))
                cpu[(kind, name)].append(1000.0 * (t_many - t_one) / (repeat - 1))
    med = {k: float(np.median(v)) for k, v in cpu.items()}
    print("| view | gate > 0 (float) | bands that ran the network | skip: CPU ms/frame | vs full view | plain: CPU ms/frame | "
          "values differing, skip vs plain |")
    print("|---|---|---|---|---|---|---|")
    for name in vs:
        print(f"| {name} | {100 * vs[name][1]:.1f}% | {bands[name][0]} of {bands[name][1]} | {med[('skip', name)]:.1f} | "
              f"{med[('skip', name)] / med[('skip', 'full')]:.2f}x | {med[('plain', name)]:.1f} | {same[name]} |")
    print("per round (skip, ms):", {n: [round(x, 1) for x in cpu[("skip", n)]] for n in vs})
    print("per round (plain, ms):", {n: [round(x, 1) for x in cpu[("plain", n)]] for n in vs})


if __name__ == "__main__":
    main()
