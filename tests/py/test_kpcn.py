"""The kernel-predicting RDAE (models.KernelDenoise, zoo family kpcn, issue 14)
through the toolchain: a tiny one with random weights (logits far from
uniform) exported by export.py (Softmax, ai.fovea.KernelApply, the zoo's
metadata), `fovea run --precision fp32` against torch on every output, and
`fovea compile` accepting it in fp32 and int8 (calibrated with minmax).  A few seconds."""
import os
import shutil
import subprocess
import sys
import tempfile

import numpy as np
import onnx
import torch

import fvtest
from fvtest import FOVEA, ROOT, test

sys.path.insert(0, os.path.join(ROOT, "host_tools", "zoo"))
import export as E  # noqa: E402
import models as Z  # noqa: E402

torch.set_num_threads(1)
TMP = tempfile.mkdtemp(prefix="fv_kpcn_")
H, W = 24, 40   # multiples of 4 (levels 2)


def fovea(*args):
    return subprocess.run([FOVEA] + [str(a) for a in args], capture_output=True, text=True, errors="replace")


def ok(r):
    assert r.returncode == 0, f"exit {r.returncode}: {r.stderr.strip()[-2000:]}"
    return r


def tiny_model():
    """base 4, 2 levels, k 5; the logit layer randomised too (it starts at zero)."""
    torch.manual_seed(14)
    m = Z.KernelDenoise(base=4, levels=2, kernel_size=5)
    with torch.no_grad():
        m.out.weight.normal_(0.0, 0.5)
        m.out.bias.normal_(0.0, 0.5)
    return m.eval()


_exported = {}


def exported():
    if not _exported:
        m = tiny_model()
        path = os.path.join(TMP, "kpcn_tiny.onnx")
        E.export(m, path, "kpcn_tiny")
        _exported.update(model=m, path=path)
    return _exported["model"], _exported["path"]


@test
def export_has_softmax_and_kernel_apply_and_the_denoiser_metadata():
    m, path = exported()
    g = onnx.load(path)
    ka = [n for n in g.graph.node if n.op_type == "KernelApply"]
    assert len(ka) == 1 and ka[0].domain == "ai.fovea", [(n.domain, n.op_type) for n in g.graph.node]
    assert [a.i for a in ka[0].attribute if a.name == "kernel_size"] == [5]
    assert sum(n.op_type == "Softmax" for n in g.graph.node) == 1
    meta = {p.key: p.value for p in g.metadata_props}
    assert meta["fovea.family"] == "kpcn" and meta["fovea.size_multiple"] == "4", meta
    assert meta["fovea.state"].count(":") == 3, meta["fovea.state"]
    assert E.verify(m, path) <= 1e-4


@test
def fovea_fp32_matches_torch_and_compile_accepts_it():
    m, path = exported()
    ins = Z.example_inputs(m, H, W, seed=5)
    names = [i.name for i in onnx.load(path).graph.input]
    d = os.path.join(TMP, "run")
    os.makedirs(d, exist_ok=True)
    binds = []
    for n, v in zip(names, ins):
        np.save(os.path.join(d, n + ".npy"), v.numpy())
        binds += ["--input", f"{n}={d}/{n}.npy"]
    ok(fovea("run", path, "--precision", "fp32", "--out", os.path.join(d, "out"), *binds))
    with torch.no_grad():
        want = m(*ins)
    outs = ["color_out"] + [f"state_out.{i}" for i in range(m.num_states)]
    for n, w in zip(outs, want):
        got, w = np.load(os.path.join(d, "out", n + ".npy")), w.numpy()
        assert got.shape == w.shape, (n, got.shape, w.shape)
        err = float(np.abs(got - w).max() / (np.abs(w).max() + 1e-12))
        # fp32 against fp32, a different summation order: measured 1.6e-07 to 1.9e-07
        print(f"  {n}: max rel err {err:.1e}")
        assert err <= 1e-5, (n, err)
    # a convex combination of the demodulated input: out / mod within its global range
    mod = torch.clamp(ins[1], max=Z.ALBEDO_MAX) + Z.ALBEDO_EPS
    irr, irr_out = torch.relu(ins[0]) / mod, want[0] / mod
    assert float(irr_out.max()) <= float(irr.max()) * (1 + 1e-6) and float(irr_out.min()) >= 0.0
    q = os.path.join(TMP, "kpcn_tiny.fvq")
    ok(fovea("calibrate", path, *binds, "--method", "minmax", "-o", q))
    for precision, qp in (("fp32", []), ("int8", ["--qparams", q])):
        o = os.path.join(TMP, "gen_" + precision)
        ok(fovea("compile", path, "--precision", precision, *qp, "--board", "host", "-o", o))
        for f in ("model.c", "model.h", "weights.c", "Makefile"):
            assert os.path.exists(os.path.join(o, f)), (precision, f)
        assert "kernel_apply" in open(os.path.join(o, "model.c")).read(), precision


if __name__ == "__main__":
    try:
        fvtest.main()
    finally:
        shutil.rmtree(TMP, ignore_errors=True)
