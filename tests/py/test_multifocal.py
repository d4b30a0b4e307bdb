"""The multifocal zoo model (models/multifocal.onnx, a smoke model) end to end
on the committed focal stack (tests/data/display/stack_09201_f*.exr): `fovea
info` imports it; `fovea run --precision fp32` writes the four plane layers
plane0..3.R/G/B with the plane distances and the frame's optics in the header,
and equals the torch module (models.load_zoo); int8 with a calibration writes
the same layers, close to fp32; and the torch retinal model
(host_tools/zoo/retinal.py, which training goes through) equals `fovea retinal`
on those planes."""
import glob
import os
import subprocess
import sys
import tempfile

import numpy as np
import torch

import fvtest
from fvtest import FOVEA, ROOT, read_exr, test

sys.path.insert(0, os.path.join(ROOT, "host_tools", "zoo"))
torch.set_num_threads(1)

MODEL = os.path.join(ROOT, "models", "multifocal.onnx")
STACK = os.path.join(ROOT, "tests", "data", "display", "stack_09201_f*.exr")
PLANES = [f"plane{k}.{c}" for k in range(4) for c in "RGB"]
REL_L2_FP32 = 1e-5      # fp32 reference against torch, as tests/py/test_float_vs_torch.py
REL_L2_INT8 = 0.05      # int8 planes against fp32 (measured 0.0081 on this smoke model, c92a29929504)
RETINAL_ABS = 1e-6      # fovea retinal against retinal.retinal_image in float64 (measured 1.5e-7)


def fovea(*args):
    r = subprocess.run([FOVEA, *args], capture_output=True, text=True, errors="replace")
    assert r.returncode == 0, f"fovea {' '.join(args[:2])}: {r.stderr.strip()}"
    return r


def rel_l2(a, b):
    a, b = np.asarray(a, np.float64).ravel(), np.asarray(b, np.float64).ravel()
    return np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-30)


def planes_of(path):
    ch, attrs = read_exr(path)
    assert sorted(k for k in ch) == sorted(PLANES), f"{path}: channels {sorted(ch)}"
    return np.stack([ch[n] for n in PLANES]), attrs


def run(tmp, precision, *extra):
    out = os.path.join(tmp, precision)
    fovea("run", MODEL, "--precision", precision, *extra, "--frames", STACK, "--out", out)
    return out


@test
def multifocal_imports_runs_and_matches_torch():
    from models import load_zoo
    frames = sorted(glob.glob(STACK))
    assert len(frames) == 5 and os.path.exists(MODEL), "fixtures or models/multifocal.onnx missing"
    info = fovea("info", MODEL, "--size", "64x64").stdout
    assert "output planes               1x12x64x64" in info, info[:600]
    model = load_zoo("multifocal")
    with tempfile.TemporaryDirectory() as tmp:
        fp32 = run(tmp, "fp32")
        q = os.path.join(tmp, "q.fvq")
        fovea("calibrate", MODEL, "--frames", STACK, "-o", q)
        int8 = run(tmp, "int8", "--qparams", q)
        worst32 = worst8 = 0.0
        for f in frames:
            name = os.path.basename(f)
            got, attrs = planes_of(os.path.join(fp32, name))
            ch, src = read_exr(f)
            assert attrs["fovea.plane_count"] == 4
            for k, d in enumerate(model.diopters):
                assert abs(attrs[f"fovea.plane_diopter_{k}"] - d) < 1e-6
                assert abs(attrs[f"fovea.plane_distance_{k}"] - 1 / d) < 1e-6
            for a in ("fovea.focus_distance", "fovea.aperture_radius", "fovea.focal_px"):
                assert attrs[a] == src[a], a
            t = lambda names: torch.from_numpy(np.stack([ch[n] for n in names])[None].astype(np.float32))
            one = torch.ones(1, 1, 1, 1)
            with torch.no_grad():
                want = model(t(["color.R", "color.G", "color.B"]), t(["depth.Z"]),
                             one * src["fovea.aperture_radius"], one * src["fovea.focal_px"])[0].numpy()
            worst32 = max(worst32, rel_l2(got, want))
            worst8 = max(worst8, rel_l2(planes_of(os.path.join(int8, name))[0], got))
        print(f"    fp32 vs torch rel L2 {worst32:.2e}, int8 vs fp32 {worst8:.4f}")
        assert worst32 <= REL_L2_FP32, worst32
        assert worst8 <= REL_L2_INT8, worst8


@test
def torch_retinal_equals_fovea_retinal_on_the_model_planes():
    """At every accommodation of the fixture stack (blur radii up to 7.6 px),
    with the plane file's own header, and through `fovea compare`."""
    from retinal import retinal_image
    with tempfile.TemporaryDirectory() as tmp:
        fp32 = run(tmp, "fp32")
        worst = 0.0
        for f in sorted(glob.glob(os.path.join(fp32, "*.exr"))):
            planes, attrs = planes_of(f)
            out = os.path.join(tmp, "ret", os.path.basename(f))
            os.makedirs(os.path.dirname(out), exist_ok=True)
            fovea("retinal", f, "-o", out)
            got = np.stack([read_exr(out)[0][f"color.{c}"] for c in "RGB"]).astype(np.float64)
            dist = [attrs[f"fovea.plane_distance_{k}"] for k in range(4)]
            p = torch.from_numpy(planes.reshape(4, 3, *planes.shape[1:]).astype(np.float64))
            want = retinal_image(p, dist, attrs["fovea.focus_distance"], attrs["fovea.aperture_radius"],
                                 attrs["fovea.focal_px"]).numpy()
            worst = max(worst, float(np.abs(got - want).max()))
        print(f"    fovea retinal vs torch: max abs err {worst:.2e}")
        assert worst <= RETINAL_ABS, worst
        r = subprocess.run([FOVEA, "compare", "--frames", os.path.join(tmp, "ret", "*.exr"), "--reference", STACK],
                           capture_output=True, text=True)
        assert r.returncode == 0 and "mean (5 frames)" in r.stdout, r.stderr


@test
def a_bad_output_attrs_list_is_one_line():
    import onnx
    m = onnx.load(MODEL)
    for p in m.metadata_props:
        if p.key == "fovea.output_attrs":
            p.value += ",fovea.no_such_key"
    with tempfile.TemporaryDirectory() as tmp:
        bad = os.path.join(tmp, "bad.onnx")
        onnx.save(m, bad)
        r = subprocess.run([FOVEA, "run", bad, "--precision", "fp32", "--frames", STACK, "--out",
                            os.path.join(tmp, "o")], capture_output=True, text=True)
        lines = [l for l in r.stderr.splitlines() if l.strip()]
        assert r.returncode > 0 and len(lines) == 1, (r.returncode, r.stderr)
        assert "bad.onnx" in lines[0] and "fovea.no_such_key" in lines[0], lines[0]


def check_training_resumes(name, data, *extra):
    """train.py NAME on DATA for 2 s, then --resume to 4 s: the second run
    starts at the first one's step and time and goes on; returns the history."""
    import json
    train = os.path.join(ROOT, "host_tools", "zoo", "train.py")
    with tempfile.TemporaryDirectory() as tmp:
        ck, log = os.path.join(tmp, "m.ckpt"), os.path.join(tmp, "log.json")
        base = [sys.executable, train, name, "--data", data, "--batch", "1", *extra,
                "--no-export", "--out-dir", tmp, "--checkpoint", ck, "--log", log]
        r = subprocess.run(base + ["--minutes", str(2 / 60)], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr[-2000:]
        first = torch.load(ck)
        assert first["step"] >= 1 and os.path.exists(os.path.join(tmp, name + ".pt"))
        r = subprocess.run(base + ["--minutes", str(4 / 60), "--resume"], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr[-2000:]
        assert f"resumed from {ck} at step {first['step']}" in r.stdout, r.stdout[-2000:]
        second = torch.load(ck)
        hist = json.load(open(log))["history"]
        assert second["step"] > first["step"] and second["elapsed"] > first["elapsed"], (first["step"], second["step"])
        assert hist[-1]["step"] == second["step"] and len(hist) > len(first["hist"])
        return hist


@test
def training_checkpoints_and_resumes():
    """train.py multifocal on the fixture stack for 2 s, then --resume to 4 s:
    the second run starts at the first one's step and time and goes on."""
    check_training_resumes("multifocal", os.path.dirname(STACK), "--crop", "32", "--accommodations", "2")


if __name__ == "__main__":
    fvtest.main()
