"""The light-field zoo model (models/lightfield.onnx, a smoke model) end to end
on the committed 3x3 light field (tests/data/display/lf_09202): `fovea info`
imports it; `fovea run --precision fp32` writes the nine view layers
v<ii>_<jj>.R/G/B with fovea.view_count and the frame's eye box and focal
length in the header, and equals the torch module (models.load_zoo); int8
with a calibration is close to fp32; the generated int8 code equals `fovea
run --precision int8` bit for bit on the host and under qemu (cortex-a76,
cortex-a53); the untrained model is its layered warp; a training checkpoints
and resumes.  Not in test_codegen's zoo matrix (CI time): this suite covers it."""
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
# test_codegen's compile/build/run helpers and test_multifocal's, without their tests
_own = len(fvtest._tests)
import test_codegen as CG  # noqa: E402
from test_multifocal import check_training_resumes, fovea, rel_l2  # noqa: E402
del fvtest._tests[_own:]

MODEL = os.path.join(ROOT, "models", "lightfield.onnx")
PREFIX = os.path.join(ROOT, "tests", "data", "display", "lf_09202")
CENTER = PREFIX + "_center.exr"
VIEWS = [f"v{i:02d}_{j:02d}" for i in range(3) for j in range(3)]
REL_L2_FP32 = 1e-5      # fp32 reference against torch, as tests/py/test_float_vs_torch.py
REL_L2_INT8 = 0.05      # int8 views against fp32 (measured 0.0107 on this smoke model, 1784351b69f9)


def views_of(path):
    ch, attrs = read_exr(path)
    want = [f"{v}.{c}" for v in VIEWS for c in "RGB"]
    assert sorted(ch) == sorted(want), f"{path}: channels {sorted(ch)}"
    return np.stack([ch[n] for n in want]).reshape(9, 3, *ch[want[0]].shape), attrs


def torch_views(model, src_ch, src_attrs):
    t = lambda names: torch.from_numpy(np.stack([src_ch[n] for n in names])[None].astype(np.float32))
    one = torch.ones(1, 1, 1, 1)
    with torch.no_grad():
        out = model(t(["color.R", "color.G", "color.B"]), t(["depth.Z"]),
                    one * src_attrs["fovea.eyebox_m"], one * src_attrs["fovea.focal_px"])
    return torch.cat(out, 0).numpy()


@test
def lightfield_imports_runs_and_matches_torch():
    from models import load_zoo
    assert os.path.exists(MODEL) and os.path.exists(CENTER), "fixture or models/lightfield.onnx missing"
    info = fovea("info", MODEL, "--size", "64x64").stdout
    for v in VIEWS:
        assert f"output {v:<21}1x3x64x64" in info, info[:800]
    model = load_zoo("lightfield")
    with tempfile.TemporaryDirectory() as tmp:
        fovea("run", MODEL, "--precision", "fp32", "--frames", CENTER, "--out", os.path.join(tmp, "fp32"))
        q = os.path.join(tmp, "q.fvq")
        fovea("calibrate", MODEL, "--frames", CENTER, "-o", q)
        fovea("run", MODEL, "--precision", "int8", "--qparams", q, "--frames", CENTER, "--out", os.path.join(tmp, "int8"))
        got, attrs = views_of(os.path.join(tmp, "fp32", os.path.basename(CENTER)))
        ch, src = read_exr(CENTER)
        assert attrs["fovea.view_count"] == 3
        for a in ("fovea.eyebox_m", "fovea.focal_px"):
            assert attrs[a] == src[a], a
        want = torch_views(model, ch, src)
        center = np.stack([ch[f"color.{c}"] for c in "RGB"])
        assert np.array_equal(got[4], center), "the centre view is not the input"
        e32 = max(rel_l2(g, w) for g, w in zip(got, want))
        e8 = max(rel_l2(g, w) for g, w in zip(views_of(os.path.join(tmp, "int8", os.path.basename(CENTER)))[0], got))
        print(f"    fp32 vs torch rel L2 {e32:.2e}, int8 vs fp32 {e8:.4f} (worst view)")
        assert e32 <= REL_L2_FP32, e32
        assert e8 <= REL_L2_INT8, e8
        # the layers are named as the references, so fovea compare scores a view directly
        r = subprocess.run([FOVEA, "compare", "--layer", "v00_02", "--frames",
                            os.path.join(tmp, "fp32", os.path.basename(CENTER)), "--reference", PREFIX + "_v00_02.exr"],
                           capture_output=True, text=True)
        assert r.returncode == 0 and "mean (1 frames)" in r.stdout, r.stderr


@test
def untrained_model_is_the_layered_warp():
    """With the last conv at zero, a constant-depth plane at 2 px of step
    disparity moves by exactly 2 px per grid step, as `fovea baseline
    lightfield-dibr` moves it (inside the frame: what comes in from outside
    is the centre view, not DIBR's fill)."""
    from models import build_zoo
    torch.manual_seed(0)
    m = build_zoo("lightfield").eval()
    h = w = 32
    color = torch.rand(1, 3, h, w)
    focal_px, eyebox = 100.0, 0.08          # s = 100 * 0.08 / 2 / z = 2 px at z = 2 m
    depth = torch.full((1, 1, h, w), 2.0)
    one = torch.ones(1, 1, 1, 1)
    with torch.no_grad():
        out = m(color, depth, one * eyebox, one * focal_px)
    for k, (i, j) in enumerate((i, j) for i in range(3) for j in range(3)):
        dy, dx = (1 - i) * 2, -(j - 1) * 2
        want = torch.roll(color, (dy, dx), (2, 3))[0, :, 2:-2, 2:-2]
        assert torch.equal(out[k][0, :, 2:-2, 2:-2], want), (i, j)


@test
def a_frame_without_an_eye_box_is_one_line():
    """A focal-stack frame has no fovea.eyebox_m: one line naming the file and the attribute."""
    stack = os.path.join(ROOT, "tests", "data", "display", "stack_09201_f00.exr")
    with tempfile.TemporaryDirectory() as tmp:
        r = subprocess.run([FOVEA, "run", MODEL, "--precision", "fp32", "--frames", stack, "--out",
                            os.path.join(tmp, "o")], capture_output=True, text=True)
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert r.returncode > 0 and len(lines) == 1, (r.returncode, r.stderr)
    assert "stack_09201_f00.exr" in lines[0] and "fovea.eyebox_m" in lines[0], lines[0]


@test
def generated_int8_bit_exact_on_host_and_under_qemu():
    """64x64, the fixture and its mirror image; host, a76, a53."""
    ch, attrs = read_exr(CENTER)
    with tempfile.TemporaryDirectory() as tmp:
        fdir = os.path.join(tmp, "frames")
        for k, flip in enumerate((lambda a: a, lambda a: a[:, ::-1])):
            d = os.path.join(fdir, f"frame{k:02d}")
            os.makedirs(d)
            img = lambda names: np.ascontiguousarray(np.stack([flip(ch[n]) for n in names])[None].astype(np.float32))
            np.save(os.path.join(d, "color.npy"), img(["color.R", "color.G", "color.B"]))
            np.save(os.path.join(d, "depth.npy"), img(["depth.Z"]))
            np.save(os.path.join(d, "eyebox.npy"), np.full((1, 1, 1, 1), attrs["fovea.eyebox_m"], np.float32))
            np.save(os.path.join(d, "focal_px.npy"), np.full((1, 1, 1, 1), attrs["fovea.focal_px"], np.float32))
        frames = os.path.join(fdir, "*")
        q, ref = os.path.join(tmp, "q.fvq"), os.path.join(tmp, "ref")
        fovea("calibrate", MODEL, "--frames", frames, "-o", q)
        fovea("run", MODEL, "--precision", "int8", "--qparams", q, "--frames", frames, "--out", ref)
        # one build per board (~15 s of CPU each): no 3-thread build, which
        # test_codegen's zoo matrix checks on the same kernels
        for board in ["host"] if CG.SANITIZE else ["host", "a76", "a53"]:
            d = CG.compile_model(MODEL, "int8", q, tmp, 64, 64, board)
            out = os.path.join(tmp, f"out_{board}")
            CG.run_generated(d, frames, out, CG.build(d, board))
            CG.assert_same_outputs(out, ref, f"lightfield int8 on {board}")


@test
def training_checkpoints_and_resumes():
    """train.py lightfield on the fixture for 2 s, then --resume to 4 s: the
    second run starts at the first one's step and time and goes on."""
    hist = check_training_resumes("lightfield", os.path.dirname(CENTER), "--crop", "32")
    assert "psnr_worst" in hist[-1] and "psnr_centre_view" in hist[-1], hist[-1]


if __name__ == "__main__":
    fvtest.main()
