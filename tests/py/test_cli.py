"""The CLI as a user meets it: frame sequences with recurrent state against
torch, and bad input answered with one line naming the file, a non-zero exit,
no crash and no partial output."""
import glob
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np
import torch

import fvtest
from fvtest import FOVEA, ROOT, test

sys.path.insert(0, os.path.join(ROOT, "host_tools", "zoo"))
torch.set_num_threads(1)
SEQ = os.path.join(ROOT, "tests", "data", "denoise", "seq_09001")


def fovea(*args):
    return subprocess.run([FOVEA, *args], capture_output=True, text=True, errors="replace")


def assert_clean_failure(r, must_name):
    assert r.returncode not in (0,) and r.returncode > 0, f"exit {r.returncode} (a signal is negative)"
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert len(lines) == 1, f"expected one line, got: {r.stderr!r}"
    assert must_name in lines[0], f"message does not name {must_name!r}: {lines[0]!r}"
    assert "Sanitizer" not in r.stderr


def read_exr_channels(path, names):
    """An independent EXR reader (OpenImageIO), not the project's own."""
    import OpenImageIO as oiio  # python3-openimageio
    inp = oiio.ImageInput.open(path)
    spec = inp.spec()
    data = inp.read_image(format="float")
    inp.close()
    idx = [spec.channelnames.index(n) for n in names]
    return np.stack([data[:, :, i] for i in idx])[None]


@test
def frames_carry_recurrent_state_like_torch():
    """fovea run --frames on the fixture sequence equals the torch module run
    frame by frame with its state fed back (rel L2 <= 1e-5 on every frame)."""
    from models import load_zoo
    frames = sorted(glob.glob(os.path.join(SEQ, "*.exr")))
    assert len(frames) >= 4
    model = load_zoo("rdae8")
    with tempfile.TemporaryDirectory() as tmp:
        r = fovea("run", os.path.join(ROOT, "models", "rdae8.onnx"), "--precision", "fp32",
                  "--frames", os.path.join(SEQ, "*.exr"), "--out", tmp)
        assert r.returncode == 0, r.stderr
        h, w = read_exr_channels(frames[0], ["depth.Z"]).shape[2:]
        states = [torch.zeros(s) for s in model.state_shapes(h, w)]
        for f in frames:
            layers = [["color.R", "color.G", "color.B"], ["albedo.R", "albedo.G", "albedo.B"],
                      ["normal.X", "normal.Y", "normal.Z"], ["depth.Z"], ["roughness.Y"]]
            ins = [torch.from_numpy(read_exr_channels(f, l).astype(np.float32)) for l in layers]
            with torch.no_grad():
                out, *states = model(*ins, *states)
            got = read_exr_channels(os.path.join(tmp, os.path.basename(f)), ["color.R", "color.G", "color.B"])
            e = np.linalg.norm(got - out.numpy()) / np.linalg.norm(out.numpy())
            assert e <= 1e-5, f"{os.path.basename(f)}: relative L2 {e:.3g}"


@test
def optimized_kernels_equal_the_scalar_references():
    """The interpreters' optimized convolutions (int8, fp16) give the scalar
    references' outputs bit for bit (FOVEA_REFERENCE_KERNELS=1 runs those), and
    fp32-fast stays within 1e-5 relative L2 of PyTorch on every frame."""
    from models import load_zoo
    onnx = os.path.join(ROOT, "models", "rdae8.onnx")
    glob_ = os.path.join(SEQ, "frame_00[01].exr")
    frames = sorted(glob.glob(glob_))
    assert len(frames) == 2
    with tempfile.TemporaryDirectory() as tmp:
        q = os.path.join(tmp, "q.fvq")
        r = fovea("calibrate", onnx, "--frames", glob_, "-o", q)
        assert r.returncode == 0, r.stderr
        ref_env = dict(os.environ, FOVEA_REFERENCE_KERNELS="1")
        for prec in ("int8", "fp16"):
            extra = ["--qparams", q] if prec == "int8" else []
            outs = []
            for tag, env in (("fast", None), ("ref", ref_env)):
                d = os.path.join(tmp, f"{prec}_{tag}")
                r = subprocess.run([FOVEA, "run", onnx, "--precision", prec, *extra, "--frames", glob_, "--out", d],
                                   capture_output=True, text=True, env=env)
                assert r.returncode == 0, r.stderr
                outs.append(d)
            for f in frames:
                a, b = (open(os.path.join(d, os.path.basename(f)), "rb").read() for d in outs)
                assert a == b, f"{prec} {os.path.basename(f)}: optimized and reference kernels differ"
        d = os.path.join(tmp, "fp32_fast")
        r = fovea("run", onnx, "--precision", "fp32-fast", "--frames", glob_, "--out", d)
        assert r.returncode == 0, r.stderr
        model = load_zoo("rdae8")
        h, w = read_exr_channels(frames[0], ["depth.Z"]).shape[2:]
        states = [torch.zeros(s) for s in model.state_shapes(h, w)]
        for f in frames:
            layers = [["color.R", "color.G", "color.B"], ["albedo.R", "albedo.G", "albedo.B"],
                      ["normal.X", "normal.Y", "normal.Z"], ["depth.Z"], ["roughness.Y"]]
            ins = [torch.from_numpy(read_exr_channels(f, l).astype(np.float32)) for l in layers]
            with torch.no_grad():
                out, *states = model(*ins, *states)
            got = read_exr_channels(os.path.join(d, os.path.basename(f)), ["color.R", "color.G", "color.B"])
            e = np.linalg.norm(got - out.numpy()) / np.linalg.norm(out.numpy())
            assert e <= 1e-5, f"fp32-fast {os.path.basename(f)}: relative L2 {e:.3g}"


@test
def truncated_and_garbage_models_fail_cleanly():
    src = open(os.path.join(ROOT, "models", "rdae8.onnx"), "rb").read()
    x = os.path.join(SEQ, "frame_000.exr")
    with tempfile.TemporaryDirectory() as tmp:
        bad = os.path.join(tmp, "bad.onnx")
        for cut in [0, 1, 7, 100, 1000, len(src) // 3, len(src) // 2, len(src) - 10, len(src) - 1]:
            open(bad, "wb").write(src[:cut])
            r = fovea("info", bad)
            assert_clean_failure(r, "bad.onnx")
        rng = np.random.default_rng(1)
        for trial in range(20):
            b = bytearray(src)
            for i in rng.integers(0, len(b), 8):
                b[i] = int(rng.integers(0, 256))
            open(bad, "wb").write(bytes(b))
            r = fovea("info", bad)
            assert r.returncode >= 0, f"crashed with signal {-r.returncode}"
            if r.returncode:
                assert_clean_failure(r, "bad.onnx")
        open(bad, "wb").write(open(x, "rb").read())  # a file of the wrong kind
        assert_clean_failure(fovea("info", bad), "bad.onnx")
        assert_clean_failure(fovea("info", os.path.join(tmp, "missing.onnx")), "missing.onnx")


@test
def unsupported_operator_is_named():
    class M(torch.nn.Module):  # Erf: not in codegen/ops.def (Softmax, the old example, now is)
        def forward(self, x):
            return torch.erf(x)
    with tempfile.TemporaryDirectory() as tmp:
        p = os.path.join(tmp, "erf.onnx")
        torch.onnx.export(M(), torch.rand(1, 3, 4, 4), p, opset_version=13)
        r = fovea("info", p)
        assert_clean_failure(r, "erf.onnx")
        assert "Erf" in r.stderr and "supported:" in r.stderr and "node" in r.stderr

    class G(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.c = torch.nn.Conv2d(4, 4, 3, groups=2)
        def forward(self, x):
            return self.c(x)
    with tempfile.TemporaryDirectory() as tmp:
        p = os.path.join(tmp, "grouped.onnx")
        torch.onnx.export(G(), torch.rand(1, 4, 8, 8), p, opset_version=13)
        r = fovea("info", p)
        assert_clean_failure(r, "grouped.onnx")
        assert "group 2" in r.stderr


@test
def bad_run_inputs_leave_no_output():
    model = os.path.join(ROOT, "models", "deepfocus.onnx")
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "out")
        good = os.path.join(tmp, "c.npy")
        np.save(good, np.zeros((1, 3, 8, 8), np.float32))
        bad = os.path.join(tmp, "bad.npy")
        open(bad, "wb").write(b"\x93NUMPY garbage")
        r = fovea("run", model, "--precision", "fp32", "--input", f"color={bad}", "--out", out)
        assert_clean_failure(r, "bad.npy")
        r = fovea("run", model, "--precision", "fp32", "--input", f"color={good}", "--out", out)
        assert_clean_failure(r, "depth")  # a missing input is named
        r = fovea("run", model, "--precision", "fp32", "--input", f"nosuch={good}", "--out", out)
        assert_clean_failure(r, "nosuch")
        assert not os.path.exists(out) or not os.listdir(out)
        # the output directory is a file: no crash, message names it
        blocker = os.path.join(tmp, "blocker")
        open(blocker, "w").write("x")
        ins = []
        for n, s in [("color", (1, 3, 8, 8)), ("depth", (1, 1, 8, 8)), ("focus", (1, 1, 1, 1)), ("aperture", (1, 1, 1, 1)),
                     ("focal_px", (1, 1, 1, 1))]:
            p = os.path.join(tmp, n + ".npy")
            np.save(p, np.ones(s, np.float32))
            ins += ["--input", f"{n}={p}"]
        r = fovea("run", model, "--precision", "fp32", *ins, "--out", blocker)
        assert_clean_failure(r, "blocker")
        r = fovea("run", model, "--precision", "fp32", *ins, "--out", out)
        assert r.returncode == 0, r.stderr
        assert os.listdir(out) == ["color_out.npy"]
        assert not [f for f in os.listdir(out) if "tmp" in f]


@test
def a_killed_compile_leaves_nothing_the_next_one_keeps():
    """fovea compile -o DIR writes into .DIR.tmp.<pid>.<n> beside DIR and
    renames it into place.  SIGKILL in the middle leaves that directory; the
    next compile of DIR removes it (its process is gone) and keeps one whose
    process still runs."""
    model = os.path.join(ROOT, "models", "rdae8.onnx")
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "gen")
        args = [FOVEA, "compile", model, "--precision", "fp32", "--size", "1280x720", "-o", out]
        p = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        left = []
        for _ in range(2000):  # until its temporary directory holds something
            left = glob.glob(os.path.join(tmp, ".gen.tmp.*"))
            if left and os.listdir(left[0]) or p.poll() is not None:
                break
            time.sleep(0.005)
        p.kill()
        p.wait()
        assert left, "compile finished before its temporary directory was seen"
        assert not os.path.exists(out)
        live = os.path.join(tmp, f".gen.tmp.{os.getpid()}.7")  # this process is alive
        other = os.path.join(tmp, f".gen.tmp.{p.pid}.tmp.{os.getpid()}.3")  # target "gen.tmp.<dead pid>"'s, alive
        os.mkdir(live)
        os.mkdir(other)
        r = fovea("compile", model, "--precision", "fp32", "--size", "64x32", "-o", out)
        assert r.returncode == 0, r.stderr
        assert sorted(os.listdir(tmp)) == sorted(["gen", os.path.basename(live), os.path.basename(other)]), os.listdir(tmp)


@test
def frames_with_a_missing_layer_are_named():
    with tempfile.TemporaryDirectory() as tmp:
        frames = os.path.join(tmp, "f")
        os.mkdir(frames)
        shutil.copy(os.path.join(SEQ, "frame_000.exr"), frames)
        # DeepFocus needs the header attribute fovea.focus_distance, which denoise frames lack
        r = fovea("run", os.path.join(ROOT, "models", "deepfocus.onnx"), "--precision", "fp32",
                  "--frames", os.path.join(frames, "*.exr"), "--out", os.path.join(tmp, "o"))
        assert_clean_failure(r, "frame_000.exr")
        r = fovea("run", os.path.join(ROOT, "models", "rdae8.onnx"), "--precision", "fp32",
                  "--frames", os.path.join(tmp, "none", "*.exr"), "--out", os.path.join(tmp, "o"))
        assert_clean_failure(r, "none")


@test
def every_command_has_help():
    for cmd in ["info", "run", "baseline", "compare"]:
        r = fovea(cmd, "--help")
        assert r.returncode == 0 and "usage" in r.stdout, cmd
    assert fovea("frobnicate").returncode == 2


# --- bounds on every size read (issue 19) ------------------------------------------

DEEPFOCUS = os.path.join(ROOT, "models", "deepfocus.onnx")
RDAE8 = os.path.join(ROOT, "models", "rdae8.onnx")
BAD_INTS = ["12x", "1e3", "", " 3", "0x10", "99999999999999999999", "-99999999999999999999", "3.5"]


def deepfocus_inputs(tmp, size=8):
    """--input options for DeepFocus at size x size, files in tmp."""
    ins = []
    rng = np.random.default_rng(7)
    for n, s in [("color", (1, 3, size, size)), ("depth", (1, 1, size, size)), ("focus", (1, 1, 1, 1)),
                 ("aperture", (1, 1, 1, 1))]:
        p = os.path.join(tmp, n + ".npy")
        np.save(p, (rng.random(s) * (4 if n == "depth" else 1)).astype(np.float32))
        ins += ["--input", f"{n}={p}"]
    # the zoo camera's focal length in pixels at 128 px width; before aperture,
    # which stays the last option (the callers replace it)
    p = os.path.join(tmp, "focal_px.npy")
    np.save(p, np.full((1, 1, 1, 1), 128 * 20 / 14, np.float32))
    return ins[:-2] + ["--input", f"focal_px={p}"] + ins[-2:]


@test
def numeric_flags_are_fully_validated():
    """Every numeric flag of the fovea CLI goes through one parser (host_tools/
    args.c): trailing text, blanks, exponents for integers, out-of-range and
    overflowing values are refused with one line naming the flag and the value,
    exit 2, before any file is read (atoi took "12x" as 12)."""
    cases = [(["debug", "m.onnx", "--qparams", "q", "--frames", "f"], "--top", BAD_INTS + ["0", "-1"]),
             (["profile", "t.json"], "--top", BAD_INTS + ["0"]),
             (["profile", "t.json"], "--cores", BAD_INTS + ["0"]),
             (["profile", "t.json"], "--frames-skip", BAD_INTS + ["-1"]),
             (["budget", "m.onnx", "--board", "host"], "--cores", BAD_INTS + ["0", "1048577"]),
             (["budget", "m.onnx", "--board", "host"], "--top", BAD_INTS),
             (["compile", "m.onnx", "-o", "x"], "--band-rows", BAD_INTS + ["0"]),
             (["compile", "m.onnx", "--plan"], "--band-rows", BAD_INTS + ["0", "65537"]),
             (["calibrate", "m.onnx", "--frames", "f", "-o", "q"], "--budget-psnr",
              ["3dB", "", "nan", "inf", "-inf", "1e999", "-1", "1001", " 30"]),
             (["select", "--board", "xr2", "--report", "r"], "--budget-psnr", ["30x", "nan", "1e999", ""])]
    for args, flag, values in cases:
        for v in values:
            r = fovea(*args, flag, v)
            assert r.returncode == 2, f"{args[0]} {flag} {v!r}: exit {r.returncode}, {r.stderr!r}"
            assert_clean_failure(r, f"{flag} {v}")
    for v in ["10x", "x10", "10x10x", "0x10", "10x-1", "10x99999999999999999999", " 10x10", "65537x10"]:
        r = fovea("info", RDAE8, "--size", v)
        assert r.returncode == 2, f"--size {v!r}: exit {r.returncode}"
        assert_clean_failure(r, "--size")
    for v in ["0,0,8", "0,0,8,8,", "0,0,8,8x", "0,-0,8,8x", "0, 0,8,8", "0,0,99999999999999999999,8", "8,0,8,8"]:
        r = fovea("info", RDAE8, "--size", "64x32", "--region", v)
        assert r.returncode == 2, f"--region {v!r}: exit {r.returncode}"
        assert_clean_failure(r, "--region")
    assert fovea("info", RDAE8, "--size", "64x32").returncode == 0
    assert fovea("info", RDAE8, "--size", "64x32", "--region", "0,0,8,8").returncode == 0


@test
def compile_flags_of_one_mode_are_refused_in_the_other():
    """fovea compile and --plan share one parser (host_tools/pipeline.c): a
    flag only one mode takes, or a precision neither compiles, is refused with
    one line naming the flag, exit 2, before any file is read."""
    for args, flag in [(["--plan", "-o", "x"], "-o"), (["-o", "x", "--io", "arena"], "--io"),
                       (["--plan", "--io", "disk"], "--io"), (["-o", "x", "--precision", "fp32-fast"], "--precision"),
                       (["--plan", "--precision", "mixed"], "--precision"), (["-o", "x", "--size", "0x9"], "--size"),
                       (["--plan", "--skip-unblurred"], "--skip-unblurred")]:
        r = fovea("compile", "m.onnx", *args)
        assert r.returncode == 2, f"{args}: exit {r.returncode}, {r.stderr!r}"
        assert_clean_failure(r, flag)


@test
def model_dims_past_the_bounds_are_refused():
    """Graph-input dims above FV_MAX_DIM (2^30) are refused at import, and a
    tensor past FV_MAX_ELEMS (2^32 elements) when its shape is known: the
    product of dims 2^40 x 2^40 or 3 x 2^30 x 2^30 was computed unchecked in
    int64 (undefined past 2^63) and fovea info printed it."""
    import onnx
    from onnx import TensorProto, helper

    def relu_model(path, dims):
        x = helper.make_tensor_value_info("x", TensorProto.FLOAT, dims)
        y = helper.make_tensor_value_info("y", TensorProto.FLOAT, None)
        g = helper.make_graph([helper.make_node("Relu", ["x"], ["y"])], "g", [x], [y])
        onnx.save(helper.make_model(g, opset_imports=[helper.make_opsetid("", 13)]), path)

    with tempfile.TemporaryDirectory() as tmp:
        p = os.path.join(tmp, "big.onnx")
        for dims, what in [([1 << 40, 1 << 40], "at most 1073741824"), ([1, 3, 1 << 32, 1 << 32], "at most 1073741824"),
                           ([1, 3, 1 << 30, 1 << 30], "more than 4294967296 elements"),
                           ([1, 3, 65536, 65536], "more than 4294967296 elements"),
                           ([(1 << 31) - 1, 3], "at most 1073741824")]:
            relu_model(p, dims)
            r = fovea("info", p)
            assert_clean_failure(r, "big.onnx")
            assert what in r.stderr and '"x"' in r.stderr, (dims, r.stderr)
        relu_model(p, [1, 1, 65536, 65536])  # 2^32 elements: the bound itself is allowed
        r = fovea("info", p)
        assert r.returncode == 0, r.stderr
        # a symbolic input bound past the bound by the frame size: refused after binding
        relu_model(p, [1, 1 << 20, "height", "width"])
        r = fovea("info", p, "--size", "4096x4096")
        assert_clean_failure(r, "big.onnx")
        assert "more than 4294967296 elements" in r.stderr


@test
def out_directories_get_their_parents():
    """fovea run --out a/b/c makes a and a/b (mkdir -p), for --input, --frames
    of EXR files and of .npy directories, and --dump-inputs; a file standing
    where a parent should be is named in one line."""
    with tempfile.TemporaryDirectory() as tmp:
        ins = deepfocus_inputs(tmp)
        out = os.path.join(tmp, "a", "b", "c")
        r = fovea("run", DEEPFOCUS, "--precision", "fp32", *ins, "--out", out)
        assert r.returncode == 0, r.stderr
        assert os.listdir(out) == ["color_out.npy"]
        out2 = os.path.join(tmp, "e", "f", "g")
        dump = os.path.join(tmp, "d", "e")
        r = fovea("run", RDAE8, "--precision", "fp32", "--frames", os.path.join(SEQ, "frame_00[01].exr"), "--out", out2,
                  "--dump-inputs", dump)
        assert r.returncode == 0, r.stderr
        assert sorted(os.listdir(out2)) == ["frame_000.exr", "frame_001.exr"]
        assert sorted(os.listdir(dump)) == ["frame_000", "frame_001"]
        out3 = os.path.join(tmp, "h", "i")
        r = fovea("run", RDAE8, "--precision", "fp32", "--frames", os.path.join(dump, "*"), "--out", out3)
        assert r.returncode == 0, r.stderr
        assert sorted(os.listdir(out3)) == ["frame_000", "frame_001"]
        open(os.path.join(tmp, "blocker"), "w").write("x")
        r = fovea("run", DEEPFOCUS, "--precision", "fp32", *ins, "--out", os.path.join(tmp, "blocker", "x", "y"))
        assert_clean_failure(r, "blocker")
        assert not [f for f in glob.glob(os.path.join(tmp, "**"), recursive=True) if ".tmp." in f]


@test
def calibrate_takes_inputs_as_run_does():
    """fovea calibrate --input NAME=FILE.npy: one sample bound by the code
    fovea run --input uses (names checked, a missing input named, shapes from
    the files); the .fvq then runs int8.  --budget-psnr needs frames."""
    with tempfile.TemporaryDirectory() as tmp:
        ins = deepfocus_inputs(tmp, 16)
        q = os.path.join(tmp, "q.fvq")
        r = fovea("calibrate", DEEPFOCUS, *ins, "-o", q)
        assert r.returncode == 0, r.stderr
        assert "1 sample" in r.stdout and os.path.exists(q)
        assert "frames 1" in open(q).read()
        out = os.path.join(tmp, "o")
        r = fovea("run", DEEPFOCUS, "--precision", "int8", "--qparams", q, *ins, "--out", out)
        assert r.returncode == 0, r.stderr
        got = np.load(os.path.join(out, "color_out.npy"))
        r = fovea("run", DEEPFOCUS, "--precision", "fp32", *ins, "--out", os.path.join(tmp, "f"))
        want = np.load(os.path.join(tmp, "f", "color_out.npy"))
        assert np.abs(got - want).max() < 0.1 * max(np.abs(want).max(), 1e-3), "int8 from the --input calibration is off"
        for bad, name in [(ins[:2], "depth"), (ins + ["--input", ins[1]], "given twice"),
                          (ins[:-2] + ["--input", "nosuch=" + ins[1].split("=")[1]], "nosuch"),
                          (ins[:-2] + ["--input", "aperture=" + os.path.join(tmp, "none.npy")], "none.npy"),
                          (ins[:-2] + ["--input", "aperture"], "NAME=FILE.npy")]:
            q2 = os.path.join(tmp, "q2.fvq")
            r = fovea("calibrate", DEEPFOCUS, *bad, "-o", q2)
            assert_clean_failure(r, name)
            assert not os.path.exists(q2)
        r = fovea("calibrate", DEEPFOCUS, *ins, "--budget-psnr", "30", "-o", q)
        assert r.returncode == 2 and "--budget-psnr" in r.stderr
        r = fovea("calibrate", DEEPFOCUS, *ins, "--frames", "x", "-o", q)
        assert r.returncode == 2 and "usage" in r.stderr


def on_a_terminal(args, cmd=None, env=None):
    """Runs fovea (or cmd) with stderr on a pseudo-terminal; returns (exit, stderr text)."""
    import pty
    master, slave = pty.openpty()
    p = subprocess.Popen(cmd or [FOVEA, *args], stdout=subprocess.DEVNULL, stderr=slave, env=env)
    os.close(slave)
    chunks = []
    while True:
        try:
            b = os.read(master, 65536)
        except OSError:  # EIO: the child closed its side
            break
        if not b:
            break
        chunks.append(b)
    os.close(master)
    return p.wait(), b"".join(chunks).decode(errors="replace")


@test
def long_jobs_show_progress_on_a_terminal_only():
    """run --frames, debug, compare and calibrate show "N/M frames, R/s" with
    time left on a terminal; with stderr a pipe or a file (logs) they print
    nothing there."""
    with tempfile.TemporaryDirectory() as tmp:
        frames = os.path.join(SEQ, "*.exr")
        n = len(glob.glob(frames))
        q = os.path.join(tmp, "q.fvq")
        out = os.path.join(tmp, "o")
        jobs = [("calibrate", ["calibrate", RDAE8, "--frames", frames, "-o", q]),
                ("run", ["run", RDAE8, "--precision", "fp32", "--frames", frames, "--out", out]),
                ("int8 against float", ["debug", RDAE8, "--qparams", q, "--frames", frames, "--top", "2"]),
                ("compare", ["compare", "--frames", os.path.join(out, "*.exr"), "--reference", frames])]
        for what, args in jobs:
            r = fovea(*args)
            assert r.returncode == 0 and r.stderr == "", f"{args[0]}: stderr not clean in a log: {r.stderr!r}"
            rc, err = on_a_terminal(args)
            assert rc == 0, (args[0], err)
            assert what in err and f"{n}/{n} frames" in err and "/s" in err, (args[0], err[-300:])
            assert "left" in err or "total" in err, (args[0], err[-300:])
        # an error part-way is printed whole on its own line, not after a bar that then erases it
        dump = os.path.join(tmp, "dump")
        assert fovea("run", RDAE8, "--precision", "fp32", "--frames", frames, "--out", os.path.join(tmp, "o2"),
                     "--dump-inputs", dump).returncode == 0
        os.remove(os.path.join(dump, "frame_003", "depth.npy"))
        broken = os.path.join(tmp, "broken.exr")
        open(broken, "wb").write(open(sorted(glob.glob(frames))[0], "rb").read()[:300])
        shutil.copytree(SEQ, os.path.join(tmp, "seq"))
        shutil.copy(broken, os.path.join(tmp, "seq", "frame_004.exr"))
        for args, name in [(["run", RDAE8, "--precision", "fp32", "--frames", os.path.join(dump, "*"), "--out",
                             os.path.join(tmp, "o3")], "depth.npy"),
                           (["run", RDAE8, "--precision", "fp32", "--frames", os.path.join(tmp, "seq", "*.exr"), "--out",
                             os.path.join(tmp, "o4")], "frame_004.exr"),
                           (["debug", RDAE8, "--qparams", q, "--frames", os.path.join(tmp, "seq", "*.exr")], "frame_004.exr")]:
            rc, err = on_a_terminal(args)
            assert rc == 1, (args[0], rc, err)
            # what stays visible of each line: the text after its last carriage return, less erase-to-end codes
            lines = [l.split("\r")[-1].replace("\x1b[K", "") for l in err.replace("\r\n", "\n").split("\n") if "fovea " in l]
            assert lines and lines[-1].startswith("fovea " + args[0] + ":") and name in lines[-1], (args[0], err[-400:])


FAKE_BLENDER = """#!/bin/sh
# stands in for Blender: takes 2.5 s, then writes the item's done marker
while [ "$1" != "--" ]; do shift; done; shift
mode=$1; shift
while [ $# -gt 0 ]; do case $1 in --seed) seed=$2 ;; --out) out=$2 ;; esac; shift; done
sleep 2.5; mkdir -p "$out/seq_$(printf %05d "$seed")"; echo '{}' >"$out/seq_$(printf %05d "$seed")/meta.json"
"""


@test
def training_and_rendering_show_progress_on_a_terminal_only():
    """host_tools/progress.py (train.py, render.py) draws "N/M frames, R/s,
    time left" on a terminal and nothing into a pipe; make_dataset.sh draws
    items rendered of those to do, on a terminal only."""
    snippet = ("import sys, time; sys.path.insert(0, %r); from progress import Progress\n"
               "p = Progress('[render] seq 7', 3, 'frames')\n"
               "for k in range(3):\n    time.sleep(0.15); p.clear(); print('frame', k, flush=True); p.advance()\n"
               % os.path.join(ROOT, "host_tools"))
    cmd = ["/usr/bin/python3", "-c", snippet]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    rc, err = on_a_terminal([], cmd)
    assert rc == 0 and "[render] seq 7 [" in err and "3/3 frames" in err and "/s" in err and "total" in err, err
    assert "2/3 frames" in err and "left" in err, err
    # advance() counts every step, drawn or not: 50 quick steps end at 50/50
    fast = ("import sys; sys.path.insert(0, %r); from progress import Progress\n"
            "p = Progress('quick', 50, 'items')\n"
            "for k in range(50):\n    p.advance()\n" % os.path.join(ROOT, "host_tools"))
    rc, err = on_a_terminal([], ["/usr/bin/python3", "-c", fast])
    assert rc == 0 and "50/50 items" in err, err[-300:]
    with tempfile.TemporaryDirectory() as tmp:
        os.makedirs(os.path.join(tmp, "bin"))
        fake = os.path.join(tmp, "bin", "blender")
        with open(fake, "w") as f:
            f.write(FAKE_BLENDER)
        os.chmod(fake, 0o755)
        env = dict(os.environ, PATH=os.path.join(tmp, "bin") + ":" + os.environ["PATH"], DATA=os.path.join(tmp, "d"))
        job = [os.path.join(ROOT, "host_tools/datagen/make_dataset.sh"), "1", "0", "0", "0", "0", "0", "0", "0"]
        r = subprocess.run(job, capture_output=True, text=True, env=env, cwd=ROOT)
        assert r.returncode == 0 and "items rendered" not in r.stderr + r.stdout, r.stderr
        shutil.rmtree(env["DATA"])
        rc, err = on_a_terminal([], job, env)
        assert rc == 0 and "make_dataset: 0/1 items rendered" in err, err


@test
def generated_makefile_and_runner_take_user_flags():
    """The generated Makefile keeps its include paths and -std/-ffp-contract
    with a command-line CFLAGS (make CFLAGS='-O3 -g' replaced the += flags:
    fovea/fp16.h: No such file); the runner built so gives the same outputs.
    model_run --repeat is validated (atol took "1e3" as 1)."""
    with tempfile.TemporaryDirectory() as tmp:
        gen = os.path.join(tmp, "gen")
        r = fovea("compile", RDAE8, "--precision", "fp32", "--board", "host", "--size", "128x128", "-o", gen)  # the fixture frames
        assert r.returncode == 0, r.stderr
        dry = subprocess.run(["make", "-n", "-C", gen, "CFLAGS=-O3 -g", "model_run"], capture_output=True, text=True)
        cc = [l for l in dry.stdout.splitlines() if "model.c" in l and "gcc" in l]
        assert cc and all(f in cc[0].split() for f in ["-O3", "-g", "-std=c11", "-ffp-contract=off", "-Ifovea/include"]), cc
        # the required flags come after the user's: -ffp-contract=fast cannot undo the reference rounding
        assert cc[0].index("-ffp-contract=off") > cc[0].index("-O3"), cc[0]
        r = subprocess.run(["make", "-s", "-C", gen, "CFLAGS=-O3 -g", "model_run"], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr[-2000:]
        runner = os.path.join(gen, "model_run")
        fr = os.path.join(tmp, "frames")
        r = fovea("run", RDAE8, "--precision", "fp32", "--frames", os.path.join(SEQ, "frame_00[01].exr"),
                  "--out", os.path.join(tmp, "ref"), "--dump-inputs", fr)
        assert r.returncode == 0, r.stderr
        out = os.path.join(tmp, "x", "y", "out")  # parents made, as fovea run makes them
        r = subprocess.run([runner, "--frames", os.path.join(fr, "*"), "--out", out], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        assert sorted(os.listdir(out)) == ["frame_000", "frame_001"]
        r2 = fovea("run", RDAE8, "--precision", "fp32", "--frames", os.path.join(fr, "*"), "--out", os.path.join(tmp, "rn"))
        assert r2.returncode == 0, r2.stderr
        for f in ["frame_000", "frame_001"]:
            for name in os.listdir(os.path.join(out, f)):
                a, b = np.load(os.path.join(out, f, name)), np.load(os.path.join(tmp, "rn", f, name))
                assert a.shape == b.shape and np.abs(a - b).max() <= 1e-4 * max(1.0, np.abs(b).max()), (f, name)
        r = subprocess.run([runner, "--frames", os.path.join(fr, "*"), "--out", os.path.join(tmp, "rep"), "--repeat", "3"],
                           capture_output=True, text=True)
        assert r.returncode == 0 and "6 frames" in r.stdout, (r.stdout, r.stderr)
        for v in ["0", "-1", "1e3", "3x", "", "99999999999999999999", "1073741825"]:
            r = subprocess.run([runner, "--frames", os.path.join(fr, "*"), "--out", out, "--repeat", v],
                               capture_output=True, text=True)
            assert r.returncode == 2, (v, r.returncode, r.stderr)
            lines = [l for l in r.stderr.splitlines() if l.strip()]
            assert len(lines) == 1 and "--repeat" in lines[0], (v, r.stderr)
        runner_survives_allocation_failures(runner, fr, tmp)


def runner_survives_allocation_failures(runner, frames, tmp):
    """model_run under every address-space limit from the least the loader needs
    up to the least a frame needs: each run either works or stops with one line
    and exit 1, never a signal (every allocation is checked)."""
    import resource

    def run(limit, *args):
        def cap():
            resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
        return subprocess.run([runner, *args], capture_output=True, text=True, preexec_fn=cap)

    def least(ok, lo, hi):  # the least limit in (lo, hi] for which ok() holds, ok monotone
        while hi - lo > 1 << 16:
            mid = (lo + hi) // 2
            lo, hi = (lo, mid) if ok(mid) else (mid, hi)
        return hi

    top = 1 << 34
    assert run(top).returncode == 2  # usage: starts at all
    floor = least(lambda l: run(l).returncode == 2, 0, top)
    args = ("--frames", os.path.join(frames, "*"), "--out", os.path.join(tmp, "lim"))
    enough = least(lambda l: run(l, *args).returncode == 0, floor, top)
    clean = 0
    for limit in range(floor, enough, max((enough - floor) // 40, 1 << 12)):
        r = run(limit, *args)
        assert r.returncode in (0, 1), f"limit {limit}: exit {r.returncode} (a signal?) {r.stderr[-300:]}"
        if r.returncode == 1:
            lines = [l for l in r.stderr.splitlines() if l.strip()]
            assert len(lines) == 1 and lines[0].startswith("model_run: "), f"limit {limit}: {r.stderr!r}"
            clean += 1
    assert clean > 0, f"no limit between {floor} and {enough} made an allocation fail"
    print(f"  model_run: {clean} address-space limits from {floor >> 10} to {enough >> 10} KiB: one-line errors")


if __name__ == "__main__":
    fvtest.main()
