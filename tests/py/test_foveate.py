"""Foveated frames of the integer reference (`fovea run --gaze`, host_tools/foveate.c).

- Inside the foveal disc the output is bit-identical with the full-frame run of
  the same precision: unet16 and DeepFocus, and rdae8 on its first frame, in
  int8 (and DeepFocus in fp32), with the gaze near a border so the window is
  shifted inside the frame.
- The window printed (`foveal region`) is smaller than the frame and holds the disc.
- Bad foveation options give a one-line error and a non-zero exit.
- `--foveated CONFIG`: each ring's pixels are that ring's path (checked against
  the one-ring run at the same scale), the seams are blended, the config's
  errors name the file and line, `--fovea-radius` overrides it.
- Under a saccade the recurrent state is refreshed from the first ring; the disc
  error frame by frame after the jump is within the documented bounds.
- `fovea compare --gaze`: the disc PSNR of the foveated frame equals the full model's.
- `fovea budget --foveated`: per-ring costs are the cost model's at each size.
- `fovea compile --skip-unblurred` (DeepFocus int8): bands whose blur-reach gate
  is zero are skipped, with outputs bit-identical to the plain compile and `fovea run`."""
import json
import os
import re
import shutil
import subprocess
import tempfile

import numpy as np

import fvtest
from fvtest import FOVEA, ROOT, test

TMP = tempfile.mkdtemp(prefix="fv_foveate_")


def zoo(m):
    return os.path.join(ROOT, "models", m + ".onnx")


def image_inputs(model, w, h, seed):
    """Random frames for every non-state input (focus and aperture fixed at 0.5)."""
    r = subprocess.run([FOVEA, "info", zoo(model), "--size", f"{w}x{h}"], capture_output=True, text=True, check=True)
    rng = np.random.default_rng(seed)
    res = {}
    for name, shape in re.findall(r"^  input  (\S+)\s+(\S+)$", r.stdout, re.M):
        if name.startswith("state_in"):
            continue
        x = rng.random([int(v) for v in shape.split("x")], dtype=np.float32)
        if x.size == 1:
            x[:] = 0.5
        res[name] = x
    return res


_fvq = {}


def qparams(model):
    if model not in _fvq:
        d = os.path.join(TMP, "calib_" + model)
        for f in range(3):
            os.makedirs(os.path.join(d, f"f{f}"), exist_ok=True)
            for k, v in image_inputs(model, 64, 64, 100 + f).items():
                np.save(os.path.join(d, f"f{f}", k + ".npy"), v)
        q = os.path.join(TMP, model + ".fvq")
        subprocess.run([FOVEA, "calibrate", zoo(model), "--frames", os.path.join(d, "*"), "-o", q], check=True,
                       capture_output=True)
        _fvq[model] = q
    return _fvq[model]


def run(model, inputs, precision, tag, *extra):
    d = os.path.join(TMP, tag)
    os.makedirs(d, exist_ok=True)
    args = [FOVEA, "run", zoo(model), "--precision", precision, "--out", os.path.join(d, "out"), *extra]
    if precision == "int8":
        args += ["--qparams", qparams(model)]
    for k, v in inputs.items():
        np.save(os.path.join(d, k + ".npy"), v)
        args += ["--input", f"{k}={d}/{k}.npy"]
    r = subprocess.run(args, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return np.load(os.path.join(d, "out", "color_out.npy")), r.stdout


def check_disc(model, w, h, gx, gy, radius, precision):
    inputs = image_inputs(model, w, h, 1)
    full, _ = run(model, inputs, precision, f"{model}_{precision}_full")
    fov, out = run(model, inputs, precision, f"{model}_{precision}_fov", "--gaze", f"{gx},{gy}", "--fovea-radius",
                   str(radius), "--fovea-blend", "8")
    m = re.search(r"^foveal region (\d+),(\d+),(\d+),(\d+)$", out, re.M)
    assert m, out
    x0, y0, x1, y1 = map(int, m.groups())
    assert (x1 - x0) * (y1 - y0) < w * h, f"window {x0},{y0},{x1},{y1} is the whole {w}x{h} frame"
    assert x0 <= gx - radius or x0 == 0, (x0, gx)
    assert x1 > gx + radius or x1 == w, (x1, gx)
    assert y0 <= gy - radius or y0 == 0, (y0, gy)
    assert y1 > gy + radius or y1 == h, (y1, gy)
    assert fov.shape == full.shape, (fov.shape, full.shape)
    yy, xx = np.mgrid[0:h, 0:w]
    disc = (xx - gx) ** 2 + (yy - gy) ** 2 <= radius * radius
    a, b = full[0][:, disc], fov[0][:, disc]
    bad = np.flatnonzero(a.view(np.uint32) != b.view(np.uint32))
    assert bad.size == 0, f"{model} {precision}: {bad.size} of {a.size} values differ inside the disc"
    # outside the blend the periphery is a different (cheaper) result: the test would be vacuous otherwise
    far = (xx - gx) ** 2 + (yy - gy) ** 2 > (radius + 8) ** 2
    assert (full[0][:, far] != fov[0][:, far]).any()


@test
def unet16_int8_bit_identical_inside_the_disc():
    check_disc("unet16", 448, 352, 430, 20, 16, "int8")


@test
def deepfocus_bit_identical_inside_the_disc():
    check_disc("deepfocus", 192, 192, 40, 150, 24, "int8")
    check_disc("deepfocus", 192, 192, 100, 90, 24, "fp32")


@test
def rdae8_int8_first_frame_bit_identical_inside_the_disc():
    check_disc("rdae8", 448, 352, 200, 180, 16, "int8")


def disc_psnr(a, b, gx, gy, radius):
    h, w = a.shape[-2:]
    yy, xx = np.mgrid[0:h, 0:w]
    disc = (xx - gx) ** 2 + (yy - gy) ** 2 <= radius * radius
    mse = float(np.mean((a[0][:, disc].astype(np.float64) - b[0][:, disc]) ** 2))
    return float("inf") if mse == 0 else 10 * np.log10(1 / mse)


# rdae8 int8, 640x96, R 8: gaze at x 100 for two frames, then a saccade to x 540
# (windows 320 wide: the new one was never computed), then fixed.
SACCADE = [(100, 48)] * 2 + [(540, 48)] * 6
# measured disc PSNR (dB, peak 1) against the full run from the saccade frame
# on; the bound: from this many frames after it, at least this (docs/foveation.md)
SACCADE_RECOVERY_FRAMES, SACCADE_RECOVERED_DB = 3, 25.0
# with the state refreshed from the first ring (the default): from 2 frames
# after the jump at least 30 dB, and from 4 frames no disc value off by more
# than 0.1 (no stale region left)
REFRESH_RECOVERY_FRAMES, REFRESH_RECOVERED_DB = 2, 30.0
STALE_FREE_FRAMES, STALE_MAX_ERROR = 4, 0.1


def disc_errors(a, b, gx, gy, radius):
    """PSNR (peak 1) and the largest absolute error inside the disc."""
    h, w = a.shape[-2:]
    yy, xx = np.mgrid[0:h, 0:w]
    disc = (xx - gx) ** 2 + (yy - gy) ** 2 <= radius * radius
    e = a[0][:, disc].astype(np.float64) - b[0][:, disc]
    mse = float(np.mean(e ** 2))
    return (float("inf") if mse == 0 else 10 * np.log10(1 / mse)), float(np.abs(e).max())


def noisy_sequence(d, w, h, frames):
    """rdae8's inputs for `frames` frames under d/seq/f*: one random scene, fresh noise on the colour each frame."""
    rng = np.random.default_rng(9)
    clean = image_inputs("rdae8", w, h, 3)
    for f in range(frames):
        os.makedirs(os.path.join(d, "seq", f"f{f}"), exist_ok=True)
        for k, v in clean.items():
            x = v + (0.2 * rng.standard_normal(v.shape).astype(np.float32) if k == "color" else 0)
            np.save(os.path.join(d, "seq", f"f{f}", k + ".npy"), x.astype(np.float32))


def write_gaze(path, gazes):
    with open(path, "w") as g:
        g.writelines(f"{x},{y}\n" for x, y in gazes)


@test
def rdae8_saccade_recovers_in_the_documented_frames():
    w, h, r = 640, 96, 8
    d = os.path.join(TMP, "saccade")
    noisy_sequence(d, w, h, len(SACCADE))
    write_gaze(os.path.join(d, "gaze.txt"), SACCADE)
    base = [FOVEA, "run", zoo("rdae8"), "--precision", "int8", "--qparams", qparams("rdae8"), "--frames",
            os.path.join(d, "seq", "f*")]
    fov = ["--gaze-file", os.path.join(d, "gaze.txt"), "--fovea-radius", str(r)]
    for extra, out in [([], "full"), (fov + ["--state-refresh", "keep"], "keep"), (fov, "refresh")]:
        p = subprocess.run(base + ["--out", os.path.join(d, out)] + extra, capture_output=True, text=True)
        assert p.returncode == 0, p.stderr
    errs = {}
    for out in ["keep", "refresh"]:
        errs[out] = []
        for f, (gx, gy) in enumerate(SACCADE):
            a = np.load(os.path.join(d, "full", f"f{f}", "color_out.npy"))
            b = np.load(os.path.join(d, out, f"f{f}", "color_out.npy"))
            errs[out].append(disc_errors(a, b, gx, gy, r))
        print(f"state {out}: disc PSNR / largest error per frame:",
              " ".join(f"{p:.2f}/{m:.3f}" for p, m in errs[out]))
    jump = 2
    for out in errs:
        psnr = [p for p, _ in errs[out]]
        assert psnr[0] == float("inf") and psnr[1] == float("inf"), psnr  # before the jump: bit-identical
        for k in range(SACCADE_RECOVERY_FRAMES, len(SACCADE) - jump):
            assert psnr[jump + k] >= SACCADE_RECOVERED_DB, (out, k, psnr)
    for k in range(len(SACCADE) - jump):
        p, m = errs["refresh"][jump + k]
        assert k < REFRESH_RECOVERY_FRAMES or p >= REFRESH_RECOVERED_DB, (k, errs["refresh"])
        assert k < STALE_FREE_FRAMES or m <= STALE_MAX_ERROR, (k, errs["refresh"])
    # the refresh is what makes the jump frame better than zero state
    assert errs["refresh"][jump][0] > errs["keep"][jump][0] + 3, errs


@test
def budget_costs_a_foveated_frame_as_its_two_sizes():
    """fovea budget --fovea-radius: the window and periphery costs are the cost
    model's at those sizes, and their sum is what it reports."""
    def budget(*extra):
        r = subprocess.run([FOVEA, "budget", zoo("rdae8"), "--board", "xr2", "--precision", "int8", "--estimate", *extra],
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        return r.stdout
    out = budget("--size", "1280x720", "--fovea-radius", "128")
    m = re.search(r"fovea window (\d+)x(\d+) ([\d.]+) ms \+ periphery 1/4 \((\d+)x(\d+)\) ([\d.]+) ms = ([\d.]+) ms; "
                  r"full frame ([\d.]+) ms", out)
    assert m, out
    ww, wh, fov_ms, pw, ph, per_ms, total, full = m.groups()
    assert (ww, wh, pw, ph) == ("560", "560", "320", "192"), m.groups()  # 136-px halo; 1280x720 / 4 padded to 16
    def alone(w, h):
        return float(re.search(r"per frame: ([\d.]+) ms", budget("--size", f"{w}x{h}")).group(1))
    assert abs(alone(ww, wh) - float(fov_ms)) < 1e-3 and abs(alone(pw, ph) - float(per_ms)) < 1e-3
    assert abs(float(fov_ms) + float(per_ms) - float(total)) < 2e-3
    assert float(total) < float(full)


def write_config(name, text):
    path = os.path.join(TMP, name)
    with open(path, "w") as f:
        f.write(text)
    return path


@test
def config_rings_are_their_paths_blended_at_the_seams():
    """DeepFocus fp32, 192x192, rings: the disc (12 px), the network at 1/2 to
    40 px, at 1/4 to the edge, seams 8 px.  Each ring's interior equals the
    one-ring run (--periphery-scale) at its scale, the disc the full frame's."""
    w, h, gx, gy = 192, 192, 96, 100
    cfg = write_config("rings.cfg", "# DeepFocus rings\ndegrees-per-pixel 0.25\nfovea 3   # 12 px\nblend 8\n"
                                    "ring 10 network 2  # to 40 px\nring edge network 4\n")
    inputs = image_inputs("deepfocus", w, h, 4)
    full, _ = run("deepfocus", inputs, "fp32", "cfg_full")
    fov, out = run("deepfocus", inputs, "fp32", "cfg_fov", "--gaze", f"{gx},{gy}", "--foveated", cfg)
    one = {s: run("deepfocus", inputs, "fp32", f"cfg_one{s}", "--gaze", f"{gx},{gy}", "--fovea-radius", "12",
                  "--fovea-blend", "8", "--periphery-scale", str(s))[0] for s in (2, 4)}
    yy, xx = np.mgrid[0:h, 0:w]
    d2 = (xx - gx) ** 2 + (yy - gy) ** 2
    same = lambda a, b, m: (a[0][:, m].view(np.uint32) == b[0][:, m].view(np.uint32)).all()
    assert same(fov, full, d2 <= 12 ** 2)
    ring1, ring2 = (d2 >= 20 ** 2) & (d2 <= 40 ** 2), d2 >= 48 ** 2
    assert ring1.any() and ring2.any()
    assert same(fov, one[2], ring1) and same(fov, one[4], ring2)
    assert not same(fov, one[4], ring1)  # the rings differ: the check above is not vacuous
    seam = (d2 > 40 ** 2) & (d2 < 48 ** 2)  # between the two ring values
    lo, hi = np.minimum(one[2], one[4])[0][:, seam], np.maximum(one[2], one[4])[0][:, seam]
    assert ((fov[0][:, seam] >= lo - 1e-6) & (fov[0][:, seam] <= hi + 1e-6)).all()
    # --fovea-radius overrides the config's disc
    _, out2 = run("deepfocus", inputs, "fp32", "cfg_r", "--gaze", f"{gx},{gy}", "--foveated", cfg, "--fovea-radius", "30")
    r1 = [int(v) for v in re.search(r"foveal region (\S+)", out).group(1).split(",")]
    r2 = [int(v) for v in re.search(r"foveal region (\S+)", out2).group(1).split(",")]
    assert (r2[2] - r2[0]) > (r1[2] - r1[0]), (r1, r2)


@test
def compare_gaze_disc_psnr_equals_the_full_models():
    """fovea compare --gaze: against a reference, the disc PSNR of the foveated
    frame is the full model's, digit for digit; against the full run it is inf."""
    w, h, gx, gy = 448, 352, 200, 180
    inputs = image_inputs("unet16", w, h, 5)
    full, _ = run("unet16", inputs, "int8", "cmp_full")
    run("unet16", inputs, "int8", "cmp_fov", "--gaze", f"{gx},{gy}", "--fovea-radius", "24")
    ref = os.path.join(TMP, "cmp_ref.npy")
    np.save(ref, inputs["albedo"])  # any reference: the two runs are compared against the same one

    def rings(frames, reference):
        r = subprocess.run([FOVEA, "compare", "--frames", frames, "--reference", reference, "--gaze", f"{gx},{gy}",
                            "--fovea-radius", "24"], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        head = r.stdout.splitlines()[1].split()
        row = r.stdout.splitlines()[2].split()
        return dict(zip(head[1:], row[1:]))
    a = rings(os.path.join(TMP, "cmp_fov", "out", "color_out.npy"), ref)
    b = rings(os.path.join(TMP, "cmp_full", "out", "color_out.npy"), ref)
    c = rings(os.path.join(TMP, "cmp_fov", "out", "color_out.npy"), os.path.join(TMP, "cmp_full", "out", "color_out.npy"))
    print("vs reference, foveated:", a, "full:", b, "vs full:", c)
    assert a["disc"] == b["disc"] and c["disc"] == "inf", (a, b, c)
    assert float(c["ring1"]) < 100 and a["ring1"] != b["ring1"]


@test
def budget_costs_each_ring_of_a_config():
    """fovea budget --foveated: one line per ring, each the cost model's at the
    ring's size, their sum checked against the budget: a 2.5-degree disc with
    the network at 1/8 fits rdae8 on xr2 at 720p in 11 ms, the acuity defaults do not."""
    fit = write_config("fit.cfg", "degrees-per-pixel 0.078125\nfovea 2.5\nblend 16\nring edge network 8\n")
    acuity = write_config("acuity.cfg", "degrees-per-pixel 0.078125\n")
    budgets = write_config("b11.txt", "version 1\nbudget rdae8 xr2 1280x720 int8 11.0\n")
    base = [FOVEA, "budget", zoo("rdae8"), "--board", "xr2", "--precision", "int8", "--size", "1280x720",
            "--budgets", budgets]
    def alone(w, h):
        r = subprocess.run(base[:-2] + ["--estimate", "--size", f"{w}x{h}"], capture_output=True, text=True)
        return float(re.search(r"per frame: ([\d.]+) ms", r.stdout).group(1))
    for cfg, fits in [(fit, True), (acuity, False)]:
        r = subprocess.run(base + ["--foveated", cfg], capture_output=True, text=True)
        assert r.returncode == (0 if fits else 1), r.stdout + r.stderr
        fov = re.search(r"the network on the (\d+)x(\d+) window  ([\d.]+) ms", r.stdout)
        rings = re.findall(r"at 1/(\d+) \((\d+)x(\d+)\)  ([\d.]+) ms", r.stdout)
        total = float(re.search(r"total ([\d.]+) ms", r.stdout).group(1))
        assert fov and rings, r.stdout
        assert abs(alone(fov.group(1), fov.group(2)) - float(fov.group(3))) < 1e-3
        for _, w, h, ms in rings:
            assert abs(alone(w, h) - float(ms)) < 1e-3, (w, h, ms)
        assert abs(float(fov.group(3)) + sum(float(x[3]) for x in rings) - total) < 5e-3
        assert ("within budget" in r.stdout) == fits
    r = subprocess.run(base + ["--foveated", fit, "--fovea-radius", "64", "--estimate"], capture_output=True, text=True)
    assert "disc 0-64 px" in r.stdout, r.stdout


@test
def bad_configs_fail_in_one_line_naming_file_and_line():
    inputs = image_inputs("deepfocus", 64, 64, 2)
    d = os.path.join(TMP, "badcfg")
    os.makedirs(d, exist_ok=True)
    base = [FOVEA, "run", zoo("deepfocus"), "--precision", "fp32", "--out", os.path.join(d, "out"), "--gaze", "30,30"]
    for k, v in inputs.items():
        np.save(os.path.join(d, k + ".npy"), v)
        base += ["--input", f"{k}={d}/{k}.npy"]
    cases = [("degrees-per-pixel 0.1\nrings 4 network 2\n", ":2:", "unknown key"),
             ("degrees-per-pixel -1\n", ":1:", "degrees-per-pixel"),
             ("fovea 2\nring 5 network 3\nring edge atrous\n", ":2:", "power of two"),
             ("ring 5 network\n", ":1:", "the path is"),
             ("blend 8\nring 5 network 2\nring 4 network 4\nring edge network 8\n", "", "within the 8 px blend"),
             ("ring 5 network 2\n", "", "only it, ends at 'edge'"),
             ("state refresh x\n", ":1:", "state"),
             ("degrees-per-pixel 0.1\nfovea 1\nring edge atrous\n", "", "atrous ring needs")]
    for i, (text, where, what) in enumerate(cases):
        cfg = write_config(f"bad{i}.cfg", text)
        r = subprocess.run(base + ["--foveated", cfg], capture_output=True, text=True)
        lines = r.stderr.strip().splitlines()
        assert r.returncode != 0 and len(lines) == 1, (text, r.stderr)
        assert what in lines[0] and (cfg + where) in lines[0] or (not where and what in lines[0]), (text, lines)
    r = subprocess.run(base + ["--foveated", os.path.join(d, "missing.cfg")], capture_output=True, text=True)
    assert r.returncode != 0 and "missing.cfg: cannot open" in r.stderr, r.stderr


@test
def bad_foveation_options_fail_in_one_line():
    inputs = image_inputs("deepfocus", 64, 64, 2)
    d = os.path.join(TMP, "bad")
    os.makedirs(d, exist_ok=True)
    base = [FOVEA, "run", zoo("deepfocus"), "--precision", "fp32", "--out", os.path.join(d, "out")]
    for k, v in inputs.items():
        np.save(os.path.join(d, k + ".npy"), v)
        base += ["--input", f"{k}={d}/{k}.npy"]
    for extra, what in [(["--gaze", "64,10"], "outside"), (["--gaze", "1"], "X,Y"),
                        (["--gaze", "5,5", "--periphery-scale", "3"], "power-of-two"),
                        (["--gaze-file", os.path.join(d, "missing.txt")], "cannot open")]:
        r = subprocess.run(base + extra, capture_output=True, text=True)
        assert r.returncode != 0, extra
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and what in lines[0], (extra, r.stderr)


# Generated code (fovea compile --foveated, foveated_run): rdae8 int8 at 640x96,
# a 8 px disc and the network at 1/4 beyond it; the gaze moves
# 24 px a frame, then jumps across the frame and moves back (the state refresh runs).
GEN_GAZE = [(160, 48), (184, 48), (208, 40), (232, 48), (540, 48), (540, 48), (516, 56), (492, 56)]
GEN_CONFIG = "degrees-per-pixel 1\nfovea 16\nblend 8\nring edge network 4\nstate refresh 2\n"
# the boards foveated_run is built for and run on, each against the same reference
GEN_BOARDS = {"host": ("", ""), "a76": ("aarch64-linux-gnu-", "qemu-aarch64 -cpu cortex-a76 -L /usr/aarch64-linux-gnu"),
              "a53": ("aarch64-linux-gnu-", "qemu-aarch64 -cpu cortex-a53 -L /usr/aarch64-linux-gnu")}


def regions(stdout):
    return re.findall(r"^foveal region (\d+,\d+,\d+,\d+)$", stdout, re.M)


_built = {}


def built_foveated(board):
    """fovea compile --foveated of GEN_CONFIG for board, foveated_run built; (dir, compile's stdout)."""
    if board not in _built:
        out = os.path.join(TMP, "c_" + board)
        c = subprocess.run([FOVEA, "compile", zoo("rdae8"), "--precision", "int8", "--qparams", qparams("rdae8"), "--size",
                            "640x96", "--board", board, "--foveated", write_config("gen.cfg", GEN_CONFIG), "--fovea-radius",
                            "8", "-o", out], capture_output=True, text=True)
        assert c.returncode == 0, c.stderr
        m = subprocess.run(["make", "-s", "-C", out, f"CROSS_COMPILE={GEN_BOARDS[board][0]}"], capture_output=True, text=True)
        assert m.returncode == 0, m.stderr[-2000:]
        _built[board] = out, c.stdout
    return _built[board]


@test
def generated_foveated_rdae8_int8_bit_exact_with_fovea_run():
    """foveated_run's frames equal fovea run --gaze --foveated's bit for bit, on
    every pixel of every frame, natively and under qemu (a76, a53), and it prints the same regions."""
    d = os.path.join(TMP, "gen")
    noisy_sequence(d, 640, 96, len(GEN_GAZE))
    write_gaze(os.path.join(d, "gaze.txt"), GEN_GAZE)
    frames = os.path.join(d, "seq", "f*")
    r = subprocess.run([FOVEA, "run", zoo("rdae8"), "--precision", "int8", "--qparams", qparams("rdae8"), "--frames", frames,
                        "--gaze-file", os.path.join(d, "gaze.txt"), "--foveated", write_config("gen.cfg", GEN_CONFIG),
                        "--fovea-radius", "8", "--out", os.path.join(d, "ref")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    want = regions(r.stdout)
    assert len(want) == len(GEN_GAZE) and len(set(want)) > 4, want  # the window moved, and jumped
    for board, (cross, qemu) in GEN_BOARDS.items():
        if qemu and not shutil.which(qemu.split()[0]):
            fvtest.skipped(f"{qemu.split()[0]} is not installed")
            continue
        out, _ = built_foveated(board)
        g = subprocess.run(qemu.split() + [os.path.join(out, "foveated_run"), "--frames", frames, "--gaze-file",
                                           os.path.join(d, "gaze.txt"), "--out", os.path.join(d, "o_" + board)],
                           capture_output=True, text=True)
        assert g.returncode == 0, g.stderr
        assert regions(g.stdout) == want, (board, regions(g.stdout), want)
        for f in range(len(GEN_GAZE)):
            a = np.load(os.path.join(d, "ref", f"f{f}", "color_out.npy"))
            b = np.load(os.path.join(d, "o_" + board, f"f{f}", "color_out.npy"))
            assert a.shape == b.shape, (board, f, a.shape, b.shape)
            bad = int(np.count_nonzero(a.view(np.uint32) != b.view(np.uint32)))
            assert bad == 0, f"{board}: frame {f}: {bad} of {a.size} values differ from fovea run --gaze"
        print(f"{board}: {len(GEN_GAZE)} frames bit-identical with fovea run --gaze; regions {' '.join(want)}")


@test
def generated_foveated_paths_are_plain_compiles_and_bad_use_fails_in_one_line():
    """DIR/window/ is the plain compile at the window's size; what generated
    foveation does not take is refused in one line, and so are bad runner flags."""
    out, summary = built_foveated("host")
    m = re.search(r"window (\d+)x(\d+)", summary)
    assert m, summary
    plain = os.path.join(TMP, "gen_plain_window")
    p = subprocess.run([FOVEA, "compile", zoo("rdae8"), "--precision", "int8", "--qparams", qparams("rdae8"), "--size",
                        f"{m.group(1)}x{m.group(2)}", "-o", plain], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    diff = subprocess.run(["diff", "-r", plain, os.path.join(out, "window")], capture_output=True, text=True)
    assert diff.returncode == 0, diff.stdout[:2000]
    cfg = write_config("gen_df.cfg", "degrees-per-pixel 1\nfovea 16\nblend 8\nring edge network 4\n")
    for args, what in [([zoo("deepfocus"), "--precision", "fp32", "--size", "192x192", "--foveated", cfg], "not frame-sized"),
                       ([zoo("rdae8"), "--precision", "fp32", "--size", "640x96", "--foveated", write_config(
                           "gen_atrous.cfg", "degrees-per-pixel 1\nfovea 16\nblend 8\nring edge atrous\n")], "network S"),
                       ([zoo("rdae8"), "--plan", "--foveated", cfg], "writes code"),
                       ([zoo("rdae8"), "--fovea-radius", "8", "-o", os.path.join(TMP, "x")], "only with --foveated")]:
        r = subprocess.run([FOVEA, "compile", *args] + ([] if "--plan" in args or "-o" in args else
                                                         ["-o", os.path.join(TMP, "gen_bad")]), capture_output=True, text=True)
        lines = r.stderr.strip().splitlines()
        assert r.returncode != 0 and len(lines) == 1 and what in lines[0], (args, r.stderr)
    d = os.path.join(TMP, "gen")  # the sequence of the bit-exact test, or a new one
    if not os.path.isdir(os.path.join(d, "seq")):
        noisy_sequence(d, 640, 96, 1)
    for extra, what in [(["--gaze", "640,10"], "inside"), (["--gaze", "7"], "X,Y"), (["--fovea-radius", "0"], "expected"),
                        (["--gaze", "300,48", "--fovea-radius", "60"], "needs more than"),
                        (["--gaze-file", os.path.join(TMP, "missing.txt")], "missing.txt")]:
        r = subprocess.run([os.path.join(out, "foveated_run"), "--frames", os.path.join(d, "seq", "f0"), "--out",
                            os.path.join(TMP, "gen_bad_out"), *extra], capture_output=True, text=True)
        lines = r.stderr.strip().splitlines()
        assert r.returncode != 0 and len(lines) == 1 and what in lines[0], (extra, r.stderr)


def focus_view(w, h, defocused_rows, seed):
    """DeepFocus inputs whose depth is off the focus distance on the top
    `defocused_rows` rows only (all of them: h, none: 0); the blur reach then
    spreads the gate at most 10 rows further.  color holds some +0 and -0."""
    rng = np.random.default_rng(seed)
    color = rng.random((1, 3, h, w), dtype=np.float32)
    color.flat[::7] = 0.0
    color.flat[3::11] = -0.0
    depth = np.ones((1, 1, h, w), np.float32)
    depth[:, :, :defocused_rows] = 0.2
    scalar = lambda v: np.full((1, 1, 1, 1), v, np.float32)
    return {"color": color, "depth": depth, "focus": scalar(1.0), "aperture": scalar(0.05), "focal_px": scalar(100.0)}


@test
def generated_deepfocus_skips_unblurred_bands_bit_exact():
    """`fovea compile --skip-unblurred` (DeepFocus int8, 96x64 in 4 bands of
    16 rows): the skipping code's outputs equal the plain compile's and
    `fovea run`'s bit for bit on views with none, the top 3 rows (the gate
    then reaches rows 0-12, 20% of the frame) and all rows off focus; the
    layers it multiplies ran in 0, 1 and 4 of the 4 bands (profile trace)."""
    w, h = 96, 64
    d = os.path.join(TMP, "skip")
    views = {"none": 0, "top": 3, "all": h}
    for i, (name, rows) in enumerate(views.items()):
        os.makedirs(os.path.join(d, "views", name), exist_ok=True)
        for k, v in focus_view(w, h, rows, 300 + i).items():
            np.save(os.path.join(d, "views", name, k + ".npy"), v)
    frames = os.path.join(d, "views", "*")
    q = os.path.join(d, "q.fvq")
    subprocess.run([FOVEA, "calibrate", zoo("deepfocus"), "--frames", frames, "-o", q], check=True, capture_output=True)
    ref = os.path.join(d, "ref")
    subprocess.run([FOVEA, "run", zoo("deepfocus"), "--precision", "int8", "--qparams", q, "--frames", frames,
                    "--out", ref], check=True, capture_output=True)
    outs = {}
    for kind, extra in [("plain", []), ("skip", ["--skip-unblurred"])]:
        g = os.path.join(d, "gen_" + kind)
        subprocess.run([FOVEA, "compile", zoo("deepfocus"), "--precision", "int8", "--qparams", q, "--size", f"{w}x{h}",
                        "--band-rows", "16", *extra, "-o", g], check=True, capture_output=True)
        with open(os.path.join(g, "model.c")) as f:
            assert ("skip_band" in f.read()) == (kind == "skip"), kind
        binary = "model_run_profile" if kind == "skip" else "model_run"  # one build each: the trace's is below
        subprocess.run(["make", "-s", "-C", g, binary], check=True, capture_output=True)
        outs[kind] = os.path.join(d, "out_" + kind)
        subprocess.run([os.path.join(g, binary), "--frames", frames, "--out", outs[kind]], check=True, capture_output=True)
    for name in views:
        want = np.load(os.path.join(ref, name, "color_out.npy"))
        for kind in outs:
            got = np.load(os.path.join(outs[kind], name, "color_out.npy"))
            bad = np.flatnonzero(got.view(np.uint32) != want.view(np.uint32))
            assert bad.size == 0, f"{name} view, {kind}: {bad.size} of {got.size} values differ from fovea run"
    # which bands ran the network: events of the last convolution, one per band that ran it
    g = os.path.join(d, "gen_skip")
    for name, want_bands in [("none", 0), ("top", 1), ("all", 4)]:
        trace = os.path.join(d, f"trace_{name}.json")
        subprocess.run([os.path.join(g, "model_run_profile"), "--frames", os.path.join(d, "views", name), "--out",
                        os.path.join(d, "out_prof"), "--profile", trace], check=True, capture_output=True)
        with open(trace) as f:
            events = json.load(f)["traceEvents"]
        ran = sum(1 for e in events if e.get("name") == "/outc/Conv")
        gates = sum(1 for e in events if e.get("name") == "/Clip_2")
        print(f"  {name} view: the network ran in {ran} of {gates} bands", flush=True)
        assert gates == 4 and ran == want_bands, (name, ran, gates)
    r = subprocess.run([FOVEA, "compile", zoo("unet16"), "--precision", "int8", "--plan", "--skip-unblurred"],
                       capture_output=True, text=True)
    assert r.returncode != 0 and len(r.stderr.strip().splitlines()) == 1 and "--skip-unblurred" in r.stderr, r.stderr
    r = subprocess.run([FOVEA, "compile", zoo("deepfocus"), "--precision", "int8", "--qparams", q, "--size", f"{w}x{h}",
                        "--skip-unblurred", "-o", os.path.join(d, "gen_untiled")], capture_output=True, text=True)
    assert r.returncode != 0 and len(r.stderr.strip().splitlines()) == 1 and "no fused chain" in r.stderr, r.stderr


if __name__ == "__main__":
    fvtest.main()
