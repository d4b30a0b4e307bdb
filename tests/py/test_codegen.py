"""The code generator's gate: generated int8 code equals the integer reference
(`fovea run --precision int8`) bit for bit, on every zoo model and on random
models (channel counts off the SIMD widths, odd sizes), natively and under qemu
(cortex-a76 with dotprod, cortex-a53 without, armv7), with 1 and 3 threads,
across recurrent frames;
fp32 and fp16 generated code against their references (tolerance stated per
test); the arena poisoned between layers changes nothing."""
import glob
import os
import shutil
import subprocess
import sys
import tempfile

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

import fvtest
from fvtest import FOVEA, ROOT, test, weight

torch.set_num_threads(1)
SANITIZE = "--sanitize" in sys.argv
DENOISE = os.path.join(ROOT, "tests", "data", "denoise", "seq_09001")
FOCUS = os.path.join(ROOT, "tests", "data", "focus")
DISPLAY = os.path.join(ROOT, "tests", "data", "display")
QEMU = {
    "a76": ("aarch64-linux-gnu-", "qemu-aarch64 -cpu cortex-a76 -L /usr/aarch64-linux-gnu"),
    "a53": ("aarch64-linux-gnu-", "qemu-aarch64 -cpu cortex-a53 -L /usr/aarch64-linux-gnu"),
    "armv7": ("arm-linux-gnueabihf-", "qemu-arm -cpu cortex-a15 -L /usr/arm-linux-gnueabihf"),
}


def sh(cmd, **kw):
    r = subprocess.run(cmd, capture_output=True, text=True, errors="replace", **kw)
    assert r.returncode == 0, f"{cmd if isinstance(cmd, str) else ' '.join(cmd)}: {r.stderr.strip()[-2000:]}"
    return r.stdout


def read_exr(path):
    import OpenImageIO as oiio
    inp = oiio.ImageInput.open(path)
    spec = inp.spec()
    data = inp.read_image(format="float")
    attrs = {a.name: a.value for a in spec.extra_attribs}
    inp.close()
    return {n: data[:, :, i] for i, n in enumerate(spec.channelnames)}, attrs


def zoo_frames(name, tmp, h=48, w=64, count=3):
    """Frames as directories of <input>.npy, cropped from the fixtures."""
    out = []
    if name.startswith("multifocal"):
        files = sorted(glob.glob(os.path.join(DISPLAY, "stack_*_f*.exr")))[:count]
    elif name.startswith("deepfocus"):
        files = sorted(glob.glob(os.path.join(FOCUS, "*.exr")))[:count]
    else:
        files = sorted(glob.glob(os.path.join(DENOISE, "*.exr")))[:count]
    for i, f in enumerate(files):
        ch, attrs = read_exr(f)
        crop = lambda names: np.stack([ch[n][16:16 + h, 24:24 + w] for n in names])[None].astype(np.float32)
        d = os.path.join(tmp, f"frame{i:02d}")
        os.makedirs(d)
        if name.startswith("multifocal"):  # the 64x64 stack, mirrored out where h x w is larger
            grow = lambda a: np.pad(a, ((0, max(0, h - a.shape[0])), (0, max(0, w - a.shape[1]))), "symmetric")
            crop = lambda names: np.stack([grow(ch[n])[:h, :w] for n in names])[None].astype(np.float32)
            np.save(os.path.join(d, "color.npy"), crop(["color.R", "color.G", "color.B"]))
            np.save(os.path.join(d, "depth.npy"), crop(["depth.Z"]))
            np.save(os.path.join(d, "aperture.npy"), np.full((1, 1, 1, 1), attrs["fovea.aperture_radius"], np.float32))
            np.save(os.path.join(d, "focal_px.npy"), np.full((1, 1, 1, 1), attrs["fovea.focal_px"], np.float32))
        elif name.startswith("deepfocus"):
            np.save(os.path.join(d, "color.npy"), crop(["color.R", "color.G", "color.B"]))
            np.save(os.path.join(d, "depth.npy"), crop(["depth.Z"]))
            np.save(os.path.join(d, "focus.npy"), np.full((1, 1, 1, 1), attrs["fovea.focus_distance"], np.float32))
            np.save(os.path.join(d, "aperture.npy"), np.full((1, 1, 1, 1), attrs["fovea.aperture_radius"], np.float32))
            focal_px = ch["depth.Z"].shape[1] * attrs["fovea.focal_length_mm"] / attrs["fovea.sensor_width_mm"]
            np.save(os.path.join(d, "focal_px.npy"), np.full((1, 1, 1, 1), focal_px, np.float32))
        else:
            for inp, names in [("color", ["color.R", "color.G", "color.B"]), ("albedo", ["albedo.R", "albedo.G", "albedo.B"]),
                               ("normal", ["normal.X", "normal.Y", "normal.Z"]), ("depth", ["depth.Z"]), ("roughness", ["roughness.Y"])]:
                np.save(os.path.join(d, inp + ".npy"), crop(names))
        out.append(d)
    return out


def compile_model(model, precision, qparams, tmp, h, w, board="host"):
    d = os.path.join(tmp, f"gen_{precision}_{board}")
    args = [FOVEA, "compile", model, "--precision", precision, "--board", board, "--size", f"{w}x{h}", "-o", d]
    if qparams:
        args += ["--qparams", qparams]
    sh(args)
    return d


def build(d, board="host", target="model_run"):
    if board.startswith("host"):  # host, host-avx2: native, with the board's own -march
        sh(["make", "-s", "-C", d, target])
        return ""
    cross, qemu = QEMU[board]
    sh(["make", "-s", "-C", d, f"CROSS_COMPILE={cross}", target])
    return qemu


def run_generated(d, frames_glob, out, qemu="", binary="model_run"):
    cmd = (qemu.split() if qemu else []) + [os.path.join(d, binary), "--frames", frames_glob, "--out", out]
    r = sh(cmd)
    frames = sorted(glob.glob(frames_glob))
    wrote = sorted(e for e in os.listdir(out) if os.path.isdir(os.path.join(out, e)))
    assert len(wrote) == len(frames), f"{binary}: {len(frames)} input frames, {len(wrote)} output frames under {out}"
    return r


def output_set(d):
    """Every <frame>/<output>.npy under d, relative to d, less the recurrent
    state outputs (state_out.K, paired with state_in.K at import): `fovea run`
    writes them, the generated model keeps them inside."""
    return sorted(r for r in (os.path.relpath(f, d) for f in glob.glob(os.path.join(d, "*", "*.npy")))
                  if not os.path.basename(r).startswith("state_out."))


def assert_same_outputs(a, b, what, tol_ulp=0):
    """The generated runner wrote under a exactly the frames and outputs the
    reference wrote under b (a missing frame or output fails), and each equals
    the reference's (recurrent state stays inside the generated model: it shows
    in the later frames' outputs)."""
    files, want = output_set(a), output_set(b)
    assert want, f"no reference outputs under {b}"
    assert files == want, (f"{what}: outputs differ as sets: missing {sorted(set(want) - set(files))[:5]}, "
                           f"extra {sorted(set(files) - set(want))[:5]}")
    for f in (os.path.join(a, r) for r in files):
        rel = os.path.relpath(f, a)
        x, y = np.load(f), np.load(os.path.join(b, rel))
        assert x.shape == y.shape, f"{what} {rel}: shape {x.shape} vs {y.shape}"
        if tol_ulp == 0:
            bad = np.flatnonzero(x.view(np.uint32) != y.view(np.uint32))
            assert bad.size == 0, f"{what} {rel}: {bad.size} of {x.size} values differ, first at {bad[0]}: {x.flat[bad[0]]} vs {y.flat[bad[0]]}"
        else:
            ulp = np.abs(x.view(np.int32).astype(np.int64) - y.view(np.int32).astype(np.int64)).max()
            assert ulp <= tol_ulp, f"{what} {rel}: {ulp} ULP > {tol_ulp}"


# zoo models with their own suite, left out of this one's zoo matrix (CI time):
# lightfield (tests/py/test_lightfield.py)
OWN_SUITE = ("lightfield",)


def zoo_models():
    return sorted(n for n in (os.path.basename(p)[:-5] for p in glob.glob(os.path.join(ROOT, "models", "*.onnx")))
                  if n not in OWN_SUITE)


def check_int8(model, frames_dir, tmp, h, w, boards):
    q = os.path.join(tmp, "q.fvq")
    sh([FOVEA, "calibrate", model, "--frames", os.path.join(frames_dir, "*"), "-o", q])
    ref = os.path.join(tmp, "ref")
    sh([FOVEA, "run", model, "--precision", "int8", "--qparams", q, "--frames", os.path.join(frames_dir, "*"), "--out", ref])
    for board in boards:
        d = compile_model(model, "int8", q, tmp, h, w, board if board != "host" else "host")
        qemu = build(d, board)
        out = os.path.join(tmp, f"out_{board}")
        run_generated(d, os.path.join(frames_dir, "*"), out, qemu)
        assert_same_outputs(out, ref, f"{os.path.basename(model)} int8 on {board}")
        if board == "host":  # rows split over 3 threads: the same bits
            build(d, target="model_run_mt")
            sh(["make", "-s", "-C", d, "THREADS=3", "-B", "model_run_mt"])
            out_mt = os.path.join(tmp, "out_mt")
            run_generated(d, os.path.join(frames_dir, "*"), out_mt, binary="model_run_mt")
            assert_same_outputs(out_mt, ref, f"{os.path.basename(model)} int8 with 3 threads")
    return q, ref


@test
@weight(1631)
def zoo_int8_bit_exact_on_host_and_under_qemu():
    for name in zoo_models():
        with tempfile.TemporaryDirectory() as tmp:
            fdir = os.path.join(tmp, "frames")
            zoo_frames(name, fdir)
            # every zoo model natively; under qemu the smallest denoiser and DeepFocus (the
            # larger denoisers run the same kernels with more channels) to bound CI time
            boards = ["host"] if SANITIZE or name not in ("rdae8", "deepfocus") else ["host", "a76", "a53", "armv7"]
            check_int8(os.path.join(ROOT, "models", name + ".onnx"), fdir, tmp, 48, 64, boards)
            if name == "deepfocus":  # its 3x3 / 1 max pools: the general int8 ukernel, not the reference
                kernels = os.listdir(os.path.join(tmp, "gen_int8_host", "fovea", "kernels"))
                assert "maxpool_s8_scalar.c" in kernels and "pool2d_s8_ref.c" not in kernels, kernels


def assert_close(a, b, what, rel_l2):
    files, want = output_set(a), output_set(b)
    assert want and files == want, (f"{what}: outputs differ as sets: missing {sorted(set(want) - set(files))[:5]}, "
                                    f"extra {sorted(set(files) - set(want))[:5]}")
    for f in (os.path.join(a, r) for r in files):
        rel = os.path.relpath(f, a)
        x, y = np.load(f).astype(np.float64), np.load(os.path.join(b, rel)).astype(np.float64)
        e = np.linalg.norm(x - y) / max(np.linalg.norm(y), 1e-30)
        assert e <= rel_l2, f"{what} {rel}: relative L2 {e:.3g} > {rel_l2}"


@test
@weight(877)
def zoo_fp32_and_fp16_generated_match_their_references():
    """fp16: binary16 storage, every kernel computes docs/numerics.md's contract
    (widen, fp32 in the reference's order, one rounding), the optimized
    convolutions included: 0 ULP, also over 3 threads.  fp32: the optimized convolutions fuse multiply-adds (one
    rounding per tap instead of two, docs in runtime/kernels/conv2d_s8.h), so
    the bound is relative L2 <= 1e-5 against the fp32 reference."""
    for name in ["rdae8", "deepfocus"]:
        model = os.path.join(ROOT, "models", name + ".onnx")
        with tempfile.TemporaryDirectory() as tmp:
            fdir = os.path.join(tmp, "frames")
            zoo_frames(name, fdir)
            for prec in ["fp32", "fp16"]:
                ref = os.path.join(tmp, "ref_" + prec)
                sh([FOVEA, "run", model, "--precision", prec, "--frames", os.path.join(fdir, "*"), "--out", ref])
                d = compile_model(model, prec, None, tmp, 48, 64)
                build(d)
                out = os.path.join(tmp, "out_" + prec)
                run_generated(d, os.path.join(fdir, "*"), out)
                if prec == "fp16":
                    assert_same_outputs(out, ref, f"{name} {prec}", tol_ulp=0)
                    sh(["make", "-s", "-C", d, "THREADS=3", "-B", "model_run_mt"])
                    out_mt = os.path.join(tmp, "out_fp16_mt")
                    run_generated(d, os.path.join(fdir, "*"), out_mt, binary="model_run_mt")
                    assert_same_outputs(out_mt, ref, f"{name} fp16 with 3 threads", tol_ulp=0)
                else:
                    assert_close(out, ref, f"{name} {prec}", 1e-5)


@test
@weight(342)
def zoo_host_avx2_board_runs_the_avx2_kernels():
    """boards/host-avx2.mk builds with -march=haswell (AVX2, FMA, F16C, no
    AVX-512): the generator caps every x86 variant at that tier, here on a host
    that has AVX-512 too.  fp32 runs conv2d_f32_avx2 (fused multiply-adds:
    relative L2 <= 1e-5 against `fovea run`), fp16 conv2d_f16_avx2 (0 ULP) and
    int8 conv2d_s8_avx2 (bit-exact)."""
    if " avx2 " not in open("/proc/cpuinfo").read().replace("\n", " "):
        fvtest.skipped("host-avx2: this CPU has no AVX2", missing_tool=False)
        return
    for name in ["rdae8", "deepfocus"]:
        model = os.path.join(ROOT, "models", name + ".onnx")
        with tempfile.TemporaryDirectory() as tmp:
            fdir = os.path.join(tmp, "frames")
            zoo_frames(name, fdir)
            for prec, dt in [("fp32", "f32"), ("fp16", "f16")]:
                ref = os.path.join(tmp, "ref_" + prec)
                sh([FOVEA, "run", model, "--precision", prec, "--frames", os.path.join(fdir, "*"), "--out", ref])
                d = compile_model(model, prec, None, tmp, 48, 64, "host-avx2")
                with open(os.path.join(d, "model.c")) as f:
                    src = f.read()
                assert f"run_conv_{dt}(ctx, FV_ISA_AVX2," in src and "AVX512" not in src and "_avx512(" not in src, \
                    f"{name} {prec} on host-avx2: not the avx2 kernels"
                build(d, "host-avx2")
                out = os.path.join(tmp, "out_" + prec)
                run_generated(d, os.path.join(fdir, "*"), out)
                if prec == "fp16":
                    assert_same_outputs(out, ref, f"{name} fp16 on host-avx2", tol_ulp=0)
                else:
                    assert_close(out, ref, f"{name} fp32 on host-avx2", 1e-5)
            check_int8(model, fdir, tmp, 48, 64, ["host-avx2"])
            with open(os.path.join(tmp, "gen_int8_host-avx2", "model.c")) as f:
                src = f.read()
            assert "run_conv_s8(ctx, FV_ISA_AVX2," in src and "AVX512" not in src, f"{name} int8 on host-avx2: not avx2"


def arena_bytes(d):
    with open(os.path.join(d, "model.c")) as f:
        for line in f:
            if " * arena " in line:
                return int(line.split()[2])
    raise AssertionError(f"{d}/model.c: no arena line")


@test
@weight(267)
def zoo_fp16_generated_bit_exact_under_qemu_and_half_the_arena():
    """fp16 generated code on the Arm boards equals `fovea run --precision fp16`
    bit for bit: the neonfp16 convolution on cortex-a76 and cortex-a53, the REF
    one on armv7 (no __fp16 in its flags).  Its arena, binary16 storage, is at
    most 0.6x the fp32 one (the float32 model edges and int8 nothing else),
    both untiled: the same schedule, so that the ratio is the storage's alone
    (tiled, each precision and board picks its own bands, or none: DeepFocus at
    64x48 tiles in fp32 on the host and not in fp16 on the Arm boards)."""
    for name in ["rdae8", "deepfocus"]:
        model = os.path.join(ROOT, "models", name + ".onnx")
        with tempfile.TemporaryDirectory() as tmp:
            fdir = os.path.join(tmp, "frames")
            zoo_frames(name, fdir, count=2)
            ref = os.path.join(tmp, "ref")
            sh([FOVEA, "run", model, "--precision", "fp16", "--frames", os.path.join(fdir, "*"), "--out", ref])
            d32, _ = compile_tiled(model, "fp32", None, tmp, 48, 64, "untiled32", ["--untiled"])
            for board in ([] if SANITIZE else ["a76", "a53", "armv7"]):
                d16, _ = compile_tiled(model, "fp16", None, tmp, 48, 64, "untiled16", ["--untiled"], board=board)
                assert arena_bytes(d16) <= 0.6 * arena_bytes(d32), f"{name}: fp16 arena {arena_bytes(d16)} vs fp32 {arena_bytes(d32)}"
                shutil.rmtree(d16)
                d = compile_model(model, "fp16", None, tmp, 48, 64, board)
                isa = "FV_ISA_REF" if board == "armv7" else "FV_ISA_NEONFP16"
                with open(os.path.join(d, "model.c")) as f:
                    assert f"run_conv_f16(ctx, {isa}," in f.read(), f"{name} fp16 on {board}: not the {isa} convolution"
                qemu = build(d, board)
                out = os.path.join(tmp, f"out_{board}")
                run_generated(d, os.path.join(fdir, "*"), out, qemu)
                assert_same_outputs(out, ref, f"{name} fp16 on {board}", tol_ulp=0)


@test
@weight(269)
def poisoned_arena_changes_nothing_and_unused_kernels_are_left_out():
    model = os.path.join(ROOT, "models", "rdae8.onnx")
    with tempfile.TemporaryDirectory() as tmp:
        fdir = os.path.join(tmp, "frames")
        zoo_frames("rdae8", fdir)
        q, ref = check_int8(model, fdir, tmp, 48, 64, ["host"])
        d = os.path.join(tmp, "gen_int8_host")
        build(d, target="model_run_poison")
        out = os.path.join(tmp, "poisoned")
        run_generated(d, os.path.join(fdir, "*"), out, binary="model_run_poison")
        assert_same_outputs(out, ref, "rdae8 int8 with a poisoned arena")
        kernels = os.listdir(os.path.join(d, "fovea", "kernels"))
        # int8 2x2 max pooling only: its optimized kernel and no other pooling code; int8
        # convolutions without the float ones (conv2d_f32_pack.c dispatches those)
        assert "maxpool2x2_s8_scalar.c" in kernels, kernels
        assert "pool2d_f32_ref.c" not in kernels and "pool2d_s8_ref.c" not in kernels, kernels
        assert not [k for k in kernels if k.startswith(("conv2d_f32", "conv2d_f16"))], kernels
    with tempfile.TemporaryDirectory() as tmp:  # DeepFocus fp32 pools only in float (its 3x3 reach gate)
        d = compile_model(os.path.join(ROOT, "models", "deepfocus.onnx"), "fp32", None, tmp, 48, 64)
        kernels = os.listdir(os.path.join(d, "fovea", "kernels"))
        assert [k for k in kernels if "pool" in k] == ["pool2d_f32_ref.c"], kernels


def random_model(seed):
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    c = int(rng.integers(1, 7))
    cin = c
    layers = []
    for _ in range(int(rng.integers(3, 6))):
        kind = rng.choice(["conv", "conv", "leaky", "pool", "up", "cat"])
        if kind in ("conv", "leaky"):
            co, k = int(rng.choice([1, 3, 5, 7, 9, 13, 17, 21])), int(rng.choice([1, 3, 5]))
            seq = [nn.Conv2d(c, co, k, padding=k // 2, stride=int(rng.choice([1, 1, 2])))]
            seq.append(nn.LeakyReLU(0.1) if kind == "leaky" else rng.choice([nn.ReLU(), nn.ELU(), nn.Identity()]))
            layers.append(nn.Sequential(*seq))
            c = co
        elif kind == "pool":
            layers.append(nn.MaxPool2d(2, ceil_mode=True))
        elif kind == "up":
            layers.append(nn.Upsample(scale_factor=2, mode="nearest"))
        else:
            class Cat(nn.Module):
                def __init__(self, ch):
                    super().__init__()
                    self.conv = nn.Conv2d(ch, ch, 3, padding=1)

                def forward(self, x):
                    return torch.cat([x, F.leaky_relu(self.conv(x), 0.1) + x], 1)
            layers.append(Cat(c))
            c *= 2
    return nn.Sequential(*layers).eval(), cin


@test
@weight(1487)
def random_models_int8_bit_exact():
    for seed in range(4 if SANITIZE else 8):
        model, cin = random_model(seed)
        h, w = [(13, 17), (16, 16), (9, 31), (21, 8), (1, 7), (32, 24), (17, 1), (11, 11)][seed]
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "m.onnx")
            torch.onnx.export(model, torch.rand(1, cin, h, w), path, input_names=["x"], output_names=["y"], opset_version=13)
            fdir = os.path.join(tmp, "frames")
            rng = np.random.default_rng(seed)
            for f in range(2):
                os.makedirs(os.path.join(fdir, f"f{f}"))
                np.save(os.path.join(fdir, f"f{f}", "x.npy"), (rng.standard_normal((1, cin, h, w)) * 2).astype(np.float32))
            boards = ["host"] if SANITIZE else (["host", "a53"] if seed < 3 else ["host"])
            check_int8(path, fdir, tmp, h, w, boards)


def banded_case(name, tmp):
    """models/<name>.onnx, a frame size whose bands do not divide evenly, and
    the zoo frames of that size in tmp/frames: (model, h, w, frames dir)."""
    h, w = (34, 50) if name.startswith("deepfocus") else (48, 80)
    fdir = os.path.join(tmp, "frames")
    zoo_frames(name, fdir, h=h, w=w)
    return os.path.join(ROOT, "models", name + ".onnx"), h, w, fdir


def compile_tiled(model, precision, qparams, tmp, h, w, tag, extra, board="host"):
    d = os.path.join(tmp, f"gen_{precision}_{tag}")
    args = [FOVEA, "compile", model, "--precision", precision, "--board", board, "--size", f"{w}x{h}", "-o", d] + extra
    if qparams:
        args += ["--qparams", qparams]
    out = sh(args)
    chains = int(out.split(" fused chain")[0].rsplit(" ", 1)[1])
    return d, chains


@test
@weight(2046)
def tile_plans_equal_the_untiled_plan_bit_for_bit():
    """Fused chains run band by band (band buffers, halo rows recomputed) give
    the untiled code's outputs bit for bit: every zoo model in int8, the
    smallest of each family also in fp16 and fp32; bands of 1 row (poisoned
    arena), 7 rows (3 threads) and the board's own choice; under qemu a53 for
    int8.  At least one chain must run (else the test would compare the
    untiled code with itself)."""
    for name in zoo_models():
        with tempfile.TemporaryDirectory() as tmp:
            model, h, w, fdir = banded_case(name, tmp)
            q = os.path.join(tmp, "q.fvq")
            sh([FOVEA, "calibrate", model, "--frames", os.path.join(fdir, "*"), "-o", q])
            for precision in ("int8", "fp16", "fp32") if name in ("rdae8", "unet16", "deepfocus") else ("int8",):
                qp = q if precision == "int8" else None
                base, chains = compile_tiled(model, precision, qp, tmp, h, w, "untiled", ["--untiled"])
                assert chains == 0, f"{name} {precision}: --untiled planned {chains} chains"
                build(base)
                want = os.path.join(tmp, f"want_{precision}")
                run_generated(base, os.path.join(fdir, "*"), want)
                for rows in (1, 7, None):
                    tag = f"rows{rows}"
                    d, chains = compile_tiled(model, precision, qp, tmp, h, w, tag, ["--band-rows", str(rows)] if rows else [])
                    if rows:
                        assert chains >= 1, f"{name} {precision}: no chain runs with bands of {rows} rows"
                    binary = "model_run_poison" if rows == 1 else "model_run"
                    build(d, target=binary)
                    out = os.path.join(tmp, f"out_{precision}_{tag}")
                    run_generated(d, os.path.join(fdir, "*"), out, binary=binary)
                    assert_same_outputs(out, want, f"{name} {precision} bands of {rows or 'board'} rows ({chains} chains)")
                    if rows == 7:
                        sh(["make", "-s", "-C", d, "THREADS=3", "-B", "model_run_mt"])
                        out_mt = os.path.join(tmp, f"out_mt_{precision}")
                        run_generated(d, os.path.join(fdir, "*"), out_mt, binary="model_run_mt")
                        assert_same_outputs(out_mt, want, f"{name} {precision} bands of 7 rows, 3 threads")
                    shutil.rmtree(d)
            if name in ("rdae8", "deepfocus") and not SANITIZE:  # the board's kernels: NEON, no dotprod
                d, chains = compile_tiled(model, "int8", q, tmp, h, w, "a53", ["--band-rows", "3"], board="a53")
                qemu = build(d, "a53")
                out = os.path.join(tmp, "out_a53")
                run_generated(d, os.path.join(fdir, "*"), out, qemu)
                assert_same_outputs(out, os.path.join(tmp, "want_int8"), f"{name} int8 a53 bands of 3 rows ({chains} chains)")


@test
@weight(135)
def tiled_generated_code_on_the_avx2_board():
    """The AVX2 tier in generated code on every x86 host (boards/host-avx2.mk caps
    the kernels at AVX2 even on an AVX-512 machine): DeepFocus in fp32 with bands
    of 1 row (a band with no rows of a tensor calls its kernel with n = 0: the
    AVX2 crash of issue 19) equals the untiled code bit for bit, and in int8
    (the AVX2 convolution) with bands of 1 row equals `fovea run --precision
    int8` bit for bit.  The generated code must call the avx2 ukernels and,
    in int8, the FV_ISA_AVX2 convolution."""
    import platform
    if platform.machine() != "x86_64":
        fvtest.skipped("host-avx2: not an x86-64 host", missing_tool=False)
        return
    name = "deepfocus"
    with tempfile.TemporaryDirectory() as tmp:
        model, h, w, fdir = banded_case(name, tmp)
        frames = os.path.join(fdir, "*")
        q = os.path.join(tmp, "q.fvq")
        sh([FOVEA, "calibrate", model, "--frames", frames, "-o", q])
        base, _ = compile_tiled(model, "fp32", None, tmp, h, w, "avx2_untiled", ["--untiled"], board="host-avx2")
        build(base, "host-avx2")
        want = os.path.join(tmp, "want_fp32")
        run_generated(base, frames, want)
        for precision, qp in (("fp32", None), ("int8", q)):
            d, chains = compile_tiled(model, precision, qp, tmp, h, w, "avx2_rows1", ["--band-rows", "1"], board="host-avx2")
            assert chains >= 1, f"{name} {precision} on host-avx2: no chain with bands of 1 row"
            src = open(os.path.join(d, "model.c")).read()
            assert "_avx2(" in src and "_avx512(" not in src, f"{name} {precision} on host-avx2: not the avx2 ukernels"
            if precision == "int8":
                assert "FV_ISA_AVX2" in src and "FV_ISA_AVX512VNNI" not in src, f"{name} int8 on host-avx2: not the AVX2 convolution"
                want = os.path.join(tmp, "want_int8")
                sh([FOVEA, "run", model, "--precision", "int8", "--qparams", q, "--frames", frames, "--out", want])
            build(d, "host-avx2", target="model_run_poison")
            out = os.path.join(tmp, f"out_{precision}")
            run_generated(d, frames, out, binary="model_run_poison")
            assert_same_outputs(out, want, f"{name} {precision} on host-avx2, bands of 1 row ({chains} chains)")
            shutil.rmtree(d)


@test
def plan_report_is_what_compile_emits():
    """fovea compile --plan (int8 graphs planned before lowering) reports the
    arena the generated code gets: the same bytes as fovea compile -o prints,
    for every zoo model, int8 and fp16, on the xr2 profile."""
    for name in zoo_models():
        model = os.path.join(ROOT, "models", name + ".onnx")
        h, w = 64, 96
        with tempfile.TemporaryDirectory() as tmp:
            fdir = os.path.join(tmp, "frames")
            zoo_frames(name, fdir, h=h, w=w, count=1)
            q = os.path.join(tmp, "q.fvq")
            sh([FOVEA, "calibrate", model, "--frames", os.path.join(fdir, "*"), "-o", q])
            for precision in ("int8", "fp16"):
                plan = sh([FOVEA, "compile", model, "--plan", "--precision", precision, "--board", "xr2", "--size", f"{w}x{h}"])
                planned = int(plan.split("-> tiled ")[1].split()[0])
                args = [FOVEA, "compile", model, "--precision", precision, "--board", "xr2", "--size", f"{w}x{h}",
                        "-o", os.path.join(tmp, precision)] + (["--qparams", q] if precision == "int8" else [])
                emitted = int(sh(args).split("GMAC/frame, arena ")[1].split()[0])
                assert planned == emitted, f"{name} {precision}: --plan says {planned} bytes, the generated code has {emitted}"


@test
def plan_and_compile_share_defaults_and_padding():
    """--plan and -o run one pipeline (host_tools/pipeline.c): without --board
    both take the same default board, and at a frame off the size multiple
    (70x50: rdae8 runs it padded to 80x64, its frame gathered into the arena)
    --plan reports the arena the generated code gets, tiled and untiled.  The
    two parsers had different defaults (xr2 against host), and --plan planned a
    padded frame in the caller's buffers."""
    model = os.path.join(ROOT, "models", "rdae8.onnx")
    with tempfile.TemporaryDirectory() as tmp:
        for extra in ([], ["--untiled"]):
            args = ["--precision", "fp16", "--size", "70x50"] + extra
            plan = sh([FOVEA, "compile", model, "--plan"] + args)
            out = sh([FOVEA, "compile", model, "-o", os.path.join(tmp, "d")] + args)
            if not extra:  # an untiled plan names no board: it sizes no bands
                board = plan.split(", board ")[1].split()[0]
                assert f" for {board} at 70x50" in out, f"--plan board {board}, compile: {out}"
            assert "copied into the arena" in plan, plan.splitlines()[0]
            planned = int(plan.split("-> tiled ")[1].split()[0])
            emitted = int(out.split("GMAC/frame, arena ")[1].split()[0])
            assert planned == emitted, f"{extra}: --plan says {planned} bytes, the generated code has {emitted}"


@test
@weight(185)
def mixed_precision_generated_bit_exact_tiled_and_untiled():
    """--precision mixed (int8 and fp16 layers, Converts between them): the
    generated code equals `fovea run --precision mixed` bit for bit, untiled
    and with bands of 3 rows, on rdae8 and DeepFocus with a budget 1 dB above
    plain int8, which promotes some layers."""
    for name in ("rdae8", "deepfocus"):
        with tempfile.TemporaryDirectory() as tmp:
            model, h, w, fdir = banded_case(name, tmp)
            q = os.path.join(tmp, "q.fvq")
            out = sh([FOVEA, "calibrate", model, "--frames", os.path.join(fdir, "*"), "--budget-psnr", "0", "-o", q])
            p8 = float([l for l in out.splitlines() if l.startswith("mixed: round")][0].split("output PSNR ")[1].split(" dB")[0])
            sh([FOVEA, "calibrate", model, "--frames", os.path.join(fdir, "*"), "--budget-psnr", f"{p8 + 1:.2f}", "-o", q])
            text = open(q).read()
            assert " f16\n" in text and " s8\n" in text, f"{name}: the budget gave no mixed choice"
            ref = os.path.join(tmp, "ref")
            sh([FOVEA, "run", model, "--precision", "mixed", "--qparams", q, "--frames", os.path.join(fdir, "*"), "--out", ref])
            for tag, extra in (("untiled", ["--untiled"]), ("rows3", ["--band-rows", "3"])):
                d, chains = compile_tiled(model, "mixed", q, tmp, h, w, tag, extra)
                assert (chains > 0) == (tag != "untiled"), f"{name} mixed {tag}: {chains} chains"
                build(d)
                out = os.path.join(tmp, "out_" + tag)
                run_generated(d, os.path.join(fdir, "*"), out)
                assert_same_outputs(out, ref, f"{name} mixed {tag} ({chains} chains)")


class SoftmaxNet(nn.Module):
    """Softmax over the channels between two Convs (int8: in float between
    conversions), and over the width straight from the input (inner = 1)."""
    def __init__(self):
        super().__init__()
        self.c1, self.c2 = nn.Conv2d(4, 6, 3, padding=1), nn.Conv2d(6, 3, 1)

    def forward(self, x):
        return self.c2(torch.softmax(self.c1(x), dim=1)), torch.softmax(x, dim=-1)


@test
@weight(211)
def softmax_generated_equals_the_interpreter():
    """A model with Softmax compiles, and its generated code equals `fovea run`:
    int8 bit for bit, fp16 bit for bit, fp32 bit for bit
    on the Softmax of the input (z; the same kernel source) and within relative
    L2 1e-5 behind the fused multiply-add convolution (y, as for the zoo)."""
    torch.manual_seed(3)
    h, w = 12, 20
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "softmax.onnx")
        torch.onnx.export(SoftmaxNet().eval(), torch.rand(1, 4, h, w), path, input_names=["x"], output_names=["y", "z"],
                          opset_version=13)
        fdir = os.path.join(tmp, "frames")
        rng = np.random.default_rng(3)
        for f in range(2):
            os.makedirs(os.path.join(fdir, f"f{f}"))
            np.save(os.path.join(fdir, f"f{f}", "x.npy"), (rng.standard_normal((1, 4, h, w)) * 3).astype(np.float32))
        frames = os.path.join(fdir, "*")
        q = os.path.join(tmp, "q.fvq")
        sh([FOVEA, "calibrate", path, "--frames", frames, "-o", q])
        for prec, qp in (("int8", q), ("fp16", None), ("fp32", None)):
            tag = prec
            ref = os.path.join(tmp, "ref_" + tag)
            sh([FOVEA, "run", path, "--precision", prec, "--frames", frames, "--out", ref] + (["--qparams", qp] if qp else []))
            d = os.path.join(tmp, "gen_" + tag)
            sh([FOVEA, "compile", path, "--precision", prec, "--size", f"{w}x{h}", "-o", d] + (["--qparams", qp] if qp else []))
            assert "softmax_f32_ref.c" in os.listdir(os.path.join(d, "fovea", "kernels")), tag
            build(d)
            out = os.path.join(tmp, "out_" + tag)
            run_generated(d, frames, out)
            if prec == "fp32":
                assert_close(out, ref, f"softmax {tag}", 1e-5)
                for fr in ("f0", "f1"):
                    got, want = np.load(os.path.join(out, fr, "z.npy")), np.load(os.path.join(ref, fr, "z.npy"))
                    assert np.array_equal(got.view(np.uint32), want.view(np.uint32)), f"softmax fp32 {fr}/z differs"
            else:
                assert_same_outputs(out, ref, f"softmax {tag}")


if __name__ == "__main__":
    fvtest.main()
