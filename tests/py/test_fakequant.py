"""host_tools/zoo/fakequant.py computes what `fovea run --precision int8
--qparams Q` computes (docs/numerics.md, "Training sees the integer
arithmetic"), bit for bit, on the committed fixtures:

  rdae8      32x32 crops of tests/data/denoise/seq_09001, 3 frames, recurrent
             state carried: every output (the 5 int8 states, dequantized, and
             color_out after the float output stage) identical
  deepfocus  32x32 crops of the focus views 09101 f0/f1: color_out identical

The .fvq is made here by `fovea calibrate` on the same crops (minmax and
percentile).  The training mode (straight-through gradients) has the exact
values too, and its gradients reach every Conv weight.  `fakequant.py
finetune` for 3 steps equals 2 steps, then a run resumed from the
checkpoint for the third (the weights bit for bit), and writes a .pt that
load_zoo reads.  The worked requantization examples of docs/numerics.md
check the rounding of ties, which real data almost never hits."""
import glob
import os
import shutil
import subprocess
import sys
import tempfile

import numpy as np

import fvtest
from fvtest import FOVEA, ROOT, test

sys.path.insert(0, os.path.join(ROOT, "host_tools", "zoo"))
import torch  # noqa: E402

import data as D  # noqa: E402
import fakequant as FQ  # noqa: E402
import models as Z  # noqa: E402

torch.set_num_threads(1)
TMP = tempfile.mkdtemp(prefix="fv_fakequant_")
CROP = 32
DENOISE_INPUTS = ("color", "albedo", "normal", "depth", "roughness")


def fovea(*args):
    r = subprocess.run([FOVEA, *args], capture_output=True, text=True)
    assert r.returncode == 0, f"fovea {' '.join(args)}: {r.stderr}"
    return r


def denoise_frames():
    s = D.load_sequence(os.path.join(ROOT, "tests", "data", "denoise", "seq_09001"), use_cache=False)
    return [{k: s[k][t:t + 1, :, 8:8 + CROP, 16:16 + CROP].copy() for k in DENOISE_INPUTS} for t in range(3)]


def focus_frames():
    out = []
    for f in sorted(glob.glob(os.path.join(ROOT, "tests", "data", "focus", "view_09101_f*.exr"))):
        v = D.load_focus_view(f)
        fr = {k: v[k][None, :, 40:40 + CROP, 48:48 + CROP].copy() for k in ("color", "depth")}
        fr.update({k: np.full((1, 1, 1, 1), v[k], np.float32) for k in ("focus", "aperture", "focal_px")})
        out.append(fr)
    return out


def write_frames(d, frames):
    for i, fr in enumerate(frames):
        os.makedirs(os.path.join(d, f"frame_{i:03d}"), exist_ok=True)
        for k, v in fr.items():
            np.save(os.path.join(d, f"frame_{i:03d}", k + ".npy"), v.astype(np.float32))
    return os.path.join(d, "frame_*")


def fovea_int8(name, frames, method):
    """(qparams file, per-frame outputs of fovea run --precision int8)."""
    d = tempfile.mkdtemp(dir=TMP, prefix=name)
    pattern = write_frames(os.path.join(d, "in"), frames)
    onnx_path = os.path.join(ROOT, "models", name + ".onnx")
    q = os.path.join(d, "q.fvq")
    fovea("calibrate", onnx_path, "--frames", pattern, "--method", method, "-o", q)
    fovea("run", onnx_path, "--precision", "int8", "--qparams", q, "--frames", pattern, "--out", os.path.join(d, "out"))
    outs = []
    for f in sorted(glob.glob(os.path.join(d, "out", "frame_*"))):
        outs.append({os.path.basename(n)[:-4]: np.load(n) for n in glob.glob(os.path.join(f, "*.npy"))})
    assert len(outs) == len(frames), (len(outs), len(frames))
    return q, outs


def fakequant_run(fq, frames):
    states, outs = None, []
    for fr in frames:
        o = fq.run_exact({k: torch.from_numpy(v) for k, v in fr.items()}, states)
        states = fq.next_states(o)
        outs.append({k: fq.output_float(k, v).numpy() for k, v in o.items()})
    return outs


def compare(name, method):
    frames = denoise_frames() if name.startswith("rdae") else focus_frames()
    q, ref = fovea_int8(name, frames, method)
    fq = FQ.FakeQuant(Z.load_zoo(name), os.path.join(ROOT, "models", name + ".onnx"), q)
    got = fakequant_run(fq, frames)
    worst = {}
    for t, (a, b) in enumerate(zip(got, ref)):
        assert set(a) == set(b), (sorted(a), sorted(b))
        for k in a:
            diff = a[k].astype(np.float64) - b[k].astype(np.float64)
            n = int(np.count_nonzero(a[k].view(np.uint32) != b[k].view(np.uint32)))
            worst[k] = max(worst.get(k, 0), n)
            if k in fq.g.q:   # an int8 tensor: the difference in LSB
                n_lsb = np.abs(diff).max() / fq.g.q[k][0]
                print(f"  {name} {method} frame {t} {k}: {n} of {a[k].size} values differ, max {n_lsb:.2f} LSB")
            else:
                print(f"  {name} {method} frame {t} {k}: {n} of {a[k].size} values differ, max {np.abs(diff).max():.3g}")
    assert all(v == 0 for v in worst.values()), f"{name} ({method}): values that differ from fovea run: {worst}"
    return fq, frames


@test
def requantization_follows_the_worked_examples():
    """docs/numerics.md: M = 0.0123 is (1690499128, 37); 1000 -> 12, -1000 -> -12;
    ties go up: M = 0.5, 1 -> 1, -1 -> 0; quantization rounds half away from zero."""
    assert FQ.requant_from_double(0.0123) == (1690499128, 37)
    assert FQ.requant_from_double(0.5) == (1 << 30, 31)
    acc = torch.tensor([1000, -1000], dtype=torch.int64)
    assert FQ.requant_clamp(acc, 1690499128, 37, 0).tolist() == [12, -12]
    assert FQ.requant_clamp(torch.tensor([1, -1, 3, -3]), 1 << 30, 31, 0).tolist() == [1, 0, 2, -1]
    x = torch.tensor([0.5, -0.5, 1.5, -2.5, 1e9, -1e9, float("nan")])
    assert FQ.quantize(x, 1.0, 0).tolist() == [1, -1, 2, -3, 127, -128, 0]
    assert FQ.qparams_from_range(0.0, 0.0) == (1.0 / 256, 0)


@test
def a_qparams_file_of_another_model_is_refused():
    bad = os.path.join(TMP, "other.fvq")
    with open(bad, "w") as f:
        f.write("fovea-qparams 1\nmodel rdae8.onnx\nsha256 " + "0" * 64 + "\nmethod minmax\nframes 1\nprecision int8\nend\n")
    try:
        FQ.FakeQuant(Z.load_zoo("rdae8"), os.path.join(ROOT, "models", "rdae8.onnx"), bad)
    except ValueError as e:
        assert "other.fvq" in str(e) and "another model file" in str(e), e
    else:
        raise AssertionError("a .fvq of another model file was accepted")


@test
def rdae8_int8_matches_fovea_run_bit_for_bit():
    for method in ("minmax", "percentile"):
        compare("rdae8", method)


@test
def deepfocus_int8_matches_fovea_run_bit_for_bit():
    for method in ("minmax", "percentile"):
        compare("deepfocus", method)


@test
def training_mode_has_the_exact_values_and_reaches_every_weight():
    for name in ("rdae8", "deepfocus"):
        fq, frames = compare(name, "percentile")
        exact = fakequant_run(fq, frames[:2])
        states = None
        fq.module.zero_grad()
        loss = 0
        for t, fr in enumerate(frames[:2]):
            out, states = fq.forward({k: torch.from_numpy(v) for k, v in fr.items()}, states)
            for k, v in out.items():
                assert torch.equal(v.detach(), torch.from_numpy(exact[t][k])), (name, t, k)
            loss = loss + out["color_out"].mean()
        loss.backward()
        for pname, p in fq.module.named_parameters():
            if pname.endswith(".weight"):
                assert p.grad is not None and torch.isfinite(p.grad).all() and p.grad.abs().sum() > 0, (name, pname)


@test
def finetune_resumes_exactly_from_its_checkpoint():
    """3 steps in one go and 2 steps then a resumed third give the same weights."""
    frames = denoise_frames()
    q, _ = fovea_int8("rdae8", frames, "percentile")
    d = tempfile.mkdtemp(dir=TMP, prefix="ft")
    common = ["finetune", "rdae8", "--qparams", q, "--crop", "16", "--frames", "2", "--batch", "1", "--ckpt-every", "1",
              "--no-cache"]
    FQ.main(common + ["--steps", "3", "--ckpt", os.path.join(d, "a.ckpt"), "--out", os.path.join(d, "a.pt")])
    FQ.main(common + ["--steps", "2", "--ckpt", os.path.join(d, "b.ckpt"), "--out", os.path.join(d, "b2.pt")])
    assert torch.load(os.path.join(d, "b.ckpt"))["step"] == 2
    FQ.main(common + ["--steps", "3", "--ckpt", os.path.join(d, "b.ckpt"), "--out", os.path.join(d, "b.pt")])
    a, b = Z.load_zoo("rdae8", os.path.join(d, "a.pt")), Z.load_zoo("rdae8", os.path.join(d, "b.pt"))
    base = Z.load_zoo("rdae8")
    for (k, va), vb, v0 in zip(a.state_dict().items(), b.state_dict().values(), base.state_dict().values()):
        assert torch.equal(va, vb), f"{k}: resumed run differs from the uninterrupted one"
    changed = sum(not torch.equal(va, v0) for va, v0 in zip(a.state_dict().values(), base.state_dict().values()))
    assert changed > 0, "fine-tuning changed no weight"
    assert torch.load(os.path.join(d, "b.pt"))["qat"]["steps"] == 3


if __name__ == "__main__":
    try:
        fvtest.main()
    finally:
        shutil.rmtree(TMP, ignore_errors=True)
