"""The quantized paths as a user meets them, against independent references.

- int8 bit for bit: a small random Conv(+LeakyReLU/ReLU) + MaxPool + Resize
  (nearest) + Concat + Add model exported from torch, given ranges through a
  .fvq written here, run by `fovea run --precision int8`, equals a numpy
  implementation of docs/numerics.md written here (Python integers for the
  requantization, so no shortcut is shared with the C code).
- .fvq files: every calibration method gives a valid file (hash, ranges inside
  the observed min/max) that runs; a file for another model is refused with
  one line naming it; truncated and garbage files fail cleanly.
- Hard frames on the zoo denoiser (rdae8) and DeepFocus: fireflies, black,
  white, denormal and constant frames, extreme depth, NaN/+Inf/-Inf in every
  input layer, recovery from one poisoned frame, a layer beyond the fp16
  range, a bias beyond int8's accumulator, too many taps.  Bounds are PSNR of
  the tone-mapped output (docs/numerics.md, as `fovea debug` prints) against
  the float reference, stated at each test.
- A long recurrent int8 run (see long_recurrent_int8_run_stays_bounded).
- Fixed quality floors (tests/quality_floors.tsv): every zoo model's int8,
  fp16 and mixed figure on its fixture frames, and every hard case above,
  against a committed absolute floor (see "fixed quality floors" below).

Frames are 32x32 crops of the fixtures, written here with OpenImageIO (EXR)
or as .npy directories.  Calibration: seq_09001 + seq_09002 (denoiser),
views 09101 + 09102 (DeepFocus); hard frames derive from seq_09003 and view
09103.  Under `make test SANITIZE=1` (argument --sanitize) the long run is
shorter."""
import glob
import hashlib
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
from fvtest import FOVEA, ROOT, test

torch.set_num_threads(1)
SANITIZE = "--sanitize" in sys.argv
f32 = np.float32
TMP = tempfile.mkdtemp(prefix="fovea_test_quant_")
DENOISE = os.path.join(ROOT, "tests", "data", "denoise")
FOCUS = os.path.join(ROOT, "tests", "data", "focus")
DISPLAY = os.path.join(ROOT, "tests", "data", "display")
MODELS = os.path.join(ROOT, "models")
SIZE = 32

# The targets (tone-mapped output PSNR against float, dB).
INT8_TARGET = 35.0
FP16_TARGET = 55.0


def fovea(*args):
    return subprocess.run([FOVEA, *args], capture_output=True, text=True, errors="replace")


def ok(r):
    assert r.returncode == 0, f"exit {r.returncode}: {r.stderr.strip()}"
    assert "Sanitizer" not in r.stderr and "runtime error" not in r.stderr, r.stderr
    return r


def assert_clean_failure(r, must_name):
    assert r.returncode > 0, f"exit {r.returncode} (negative: a signal)\n{r.stderr}"
    assert "Sanitizer" not in r.stderr and "runtime error" not in r.stderr, r.stderr
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert len(lines) == 1, f"expected one line, got: {r.stderr!r}"
    assert must_name in lines[0], f"message does not name {must_name!r}: {lines[0]!r}"


# --- numpy implementation of docs/numerics.md (int8) -------------------------------------

def round_away(v):
    """C round/lround (half away from zero) of values exact in double."""
    v = np.asarray(v, np.float64)
    return np.sign(v) * np.floor(np.abs(v) + 0.5)


def qparams(lo, hi):
    """Scale and zero point of a range widened to contain 0; a zero range gets 1/256."""
    l, h = min(float(f32(lo)), 0.0), max(float(f32(hi)), 0.0)
    if not (h - l > 1e-30) or not np.isfinite(h - l):
        return f32(1 / 256), 0
    s = (h - l) / 255.0
    return f32(s), int(min(max(round_away(-128.0 - l / s), -128), 127))


def requant_params(M):
    """M as (m, n): m in [2^30, 2^31), M ~= m 2^-n, one rounding; n capped at 62."""
    assert np.isfinite(M) and 0 <= M < 2.0**30, M
    if M == 0:
        return 0, 31
    f, e = np.frexp(M)
    m, n = int(round_away(f * 2.0**31)), 31 - int(e)
    if m == 2**31:
        m, n = m // 2, n - 1
    if n > 62:
        m, n = int(round_away(np.ldexp(M, 62))), 62
    assert 1 <= n <= 62
    return m, n


def floor_shift(v, n):
    """floor(v / 2^n) of Python integers (exact; ties of the +2^(n-1) go up)."""
    return np.vectorize(lambda a: int(a) // (1 << n), otypes=[np.int64])(v)


def requant(acc, m, n):
    return floor_shift(np.asarray(acc, dtype=object) * m + (1 << (n - 1)), n)


def quantize(x, scale, zp):
    """The sanitising edge: NaN is 0, Inf and beyond-range values clamp."""
    x = np.asarray(x, f32)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        r = np.where(np.isnan(x), f32(0), x / f32(scale)).astype(f32)
    return np.clip(round_away(np.clip(r, -512, 512)) + zp, -128, 127).astype(np.int64)


def dequantize(q, scale, zp):
    return (f32(scale) * (q - zp).astype(f32)).astype(f32)


def conv_s8(qx, sx, zx, W, B, sy, zy, stride=1, pad=0, act=None, alpha=0.0):
    """acc = bias + sum w (x - zp) over taps inside the input; weights symmetric
    per output channel; one requantization, leaky ReLU by the sign of acc."""
    W = np.asarray(W, f32)
    oc, ic, kh, kw = W.shape
    xr = np.pad(qx - zx, ((0, 0), (0, 0), (pad, pad), (pad, pad)))  # padding is the real 0
    H, Wd = (qx.shape[2] + 2 * pad - kh) // stride + 1, (qx.shape[3] + 2 * pad - kw) // stride + 1
    out = np.zeros((1, oc, H, Wd), np.int64)
    for o in range(oc):
        mx = f32(np.max(np.abs(W[o])))
        sw = f32(mx / f32(127)) if mx > 0 else f32(1)
        qw = np.clip(round_away((W[o] / sw).astype(f32)), -127, 127).astype(np.int64)
        acc_scale = float(sx) * float(sw)
        b = int(round_away(float(B[o]) / acc_scale)) if B is not None else 0
        acc = np.full((H, Wd), max(min(b, 2**30), -2**30), np.int64)
        for c in range(ic):
            for ky in range(kh):
                for kx in range(kw):
                    acc += qw[c, ky, kx] * xr[0, c, ky:ky + stride * H:stride, kx:kx + stride * Wd:stride]
        M = acc_scale / float(sy)
        r = requant(acc, *requant_params(M))
        if act == "leaky":
            r = np.where(acc >= 0, r, requant(acc, *requant_params(M * float(f32(alpha)))))
        out[0, o] = np.clip(zy + r, max(zy, -128) if act == "relu" else -128, 127)
    return out


def rescale(q, s_in, z_in, s_out, z_out):
    """A Concat input at the output's scale (a copy when the scales match)."""
    if f32(s_in) == f32(s_out) and z_in == z_out:
        return q.copy()
    return np.clip(z_out + requant(q - z_in, *requant_params(float(s_in) / float(s_out))), -128, 127)


def add_s8(qa, sa, za, qb, sb, zb, so, zo):
    """Add: ka = round(sa/so 2^n), kb = round(sb/so 2^n), one n for both: the
    larger of the two in [2^29, 2^30) (docs: "both fit in [2^29, 2^31)")."""
    ka, kb = float(sa) / float(so), float(sb) / float(so)
    n = 0
    while max(ka, kb) * 2.0**n < 2.0**29:
        n += 1
    while max(ka, kb) * 2.0**n >= 2.0**30:
        n -= 1
    n = min(n, 62)
    ia, ib = int(round_away(np.ldexp(ka, n))), int(round_away(np.ldexp(kb, n)))
    acc = (qa - za).astype(object) * ia + (qb - zb).astype(object) * ib + (1 << (n - 1))
    return np.clip(zo + floor_shift(acc, n), -128, 127)


class SmallNet(nn.Module):
    def __init__(self):
        super().__init__()
        self.c1, self.c2 = nn.Conv2d(3, 6, 3, padding=1), nn.Conv2d(6, 7, 3, padding=1)
        self.c3, self.c4, self.c5 = nn.Conv2d(13, 5, 1), nn.Conv2d(3, 5, 3, padding=1), nn.Conv2d(5, 3, 3, padding=1)
        self.alpha = (0.1, 0.2)

    def all(self, x):
        a = F.leaky_relu(self.c1(x), self.alpha[0])
        p = F.max_pool2d(a, 2)
        b = F.leaky_relu(self.c2(p), self.alpha[1])
        u = F.interpolate(b, scale_factor=2, mode="nearest")
        c = torch.cat([a, u], 1)
        d = self.c3(c)
        e = torch.relu(self.c4(x))
        s = d + e
        y = self.c5(s)
        return dict(x=x, a=a, p=p, b=b, u=u, c=c, d=d, e=e, s=s, y=y)

    def forward(self, x):
        v = self.all(x)
        return v["y"], v["s"], v["c"]


# the exported node order; the key names the tensor each node writes
SMALLNET_NODES = [("Conv", None), ("LeakyRelu", "a"), ("MaxPool", "p"), ("Conv", None), ("LeakyRelu", "b"),
                  ("Resize", "u"), ("Concat", "c"), ("Conv", "d"), ("Conv", None), ("Relu", "e"), ("Add", "s"),
                  ("Conv", "y")]


def write_fvq(path, onnx_path, ranges):
    sha = hashlib.sha256(open(onnx_path, "rb").read()).hexdigest()
    with open(path, "w") as f:
        f.write(f"fovea-qparams 1\nmodel {os.path.basename(onnx_path)}\nsha256 {sha}\nmethod minmax\nframes 1\n"
                "precision int8\n")
        for name, (lo, hi) in ranges.items():
            f.write(f"range {name} {float(f32(lo))!r} {float(f32(hi))!r}\n")
        f.write("end\n")


def smallnet_case(seed, H, W, pow2, tmp):
    import onnx
    from onnx import numpy_helper
    torch.manual_seed(seed)
    net = SmallNet().eval()
    x = torch.randn(1, 3, H, W) * 2
    if pow2:  # power-of-two scales and multipliers: requantization meets exact ties often
        net.alpha = (0.25, 0.125)
        with torch.no_grad():
            for i, conv in enumerate([net.c1, net.c2, net.c3, net.c4, net.c5]):
                w = torch.round(conv.weight * 2**(6 + i)).clamp(-127, 127)
                w[:, 0, 0, 0] = 127  # max |w| = 127 * 2^-j in every channel: scale_w = 2^-j
                conv.weight.copy_(w / 2**(6 + i))
                conv.bias.copy_(torch.round(conv.bias * 2**12) / 2**12 + 2**-13)
            x = torch.round(x * 16) / 16 + 1 / 32
    with torch.no_grad():
        vals = {k: v.numpy() for k, v in net.all(x).items()}
    path = os.path.join(tmp, "small.onnx")
    torch.onnx.export(net, (x,), path, input_names=["x"], output_names=["y", "s", "c"], opset_version=13)
    g = onnx.load(path).graph
    inits = {i.name: numpy_helper.to_array(i) for i in g.initializer}
    nodes = [n for n in g.node if n.op_type != "Constant"]
    assert [n.op_type for n in nodes] == [op for op, _ in SMALLNET_NODES], [n.op_type for n in nodes]
    names, convs = {"x": "x"}, []
    for n, (op, key) in zip(nodes, SMALLNET_NODES):
        if key:
            names[key] = n.output[0]
        if op == "Conv":
            convs.append((inits[n.input[1]], inits[n.input[2]]))
    rng = np.random.default_rng(seed)
    ranges = {}
    for k, v in vals.items():  # every range a little narrower than the data: clamping happens
        lo, hi = float(v.min()), float(v.max())
        ranges[k] = (f32(lo * rng.uniform(0.6, 1.0)), f32(hi * rng.uniform(0.6, 1.0)))
        if pow2:  # [-128 s, 127 s] or [0, 255 s] with s = 2^-k: exact scales and zero points
            k2 = int(np.floor(np.log2(255 / max(hi - lo, 1e-6))))
            ranges[k] = (f32(-128 * 2.0**-k2), f32(127 * 2.0**-k2)) if lo < 0 else (f32(0), f32(255 * 2.0**-k2))
    q = os.path.join(tmp, "small.fvq")
    write_fvq(q, path, {names[k]: r for k, r in ranges.items()})
    xin = x.numpy().copy()
    xin[0, 0, 0, :5] = [np.nan, np.inf, -np.inf, 1e30, -1e-40]  # the edge sanitises these
    np.save(os.path.join(tmp, "x.npy"), xin.astype(f32))
    ok(fovea("run", path, "--precision", "int8", "--qparams", q, "--input", f"x={tmp}/x.npy", "--out", tmp + "/out"))
    P = {k: qparams(*r) for k, r in ranges.items()}
    P["p"], P["u"] = P["a"], P["b"]  # max pooling and nearest resizing keep their input's scale
    qx = quantize(xin, *P["x"])
    qa = conv_s8(qx, *P["x"], *convs[0], *P["a"], 1, 1, "leaky", net.alpha[0])
    qp = qa.reshape(1, 6, H // 2, 2, W // 2, 2).max(axis=(3, 5))
    qb = conv_s8(qp, *P["p"], *convs[1], *P["b"], 1, 1, "leaky", net.alpha[1])
    qu = qb.repeat(2, axis=2).repeat(2, axis=3)
    qc = np.concatenate([rescale(qa, *P["a"], *P["c"]), rescale(qu, *P["u"], *P["c"])], 1)
    qd = conv_s8(qc, *P["c"], *convs[2], *P["d"], 1, 0)
    qe = conv_s8(qx, *P["x"], *convs[3], *P["e"], 1, 1, "relu")
    qs = add_s8(qd, *P["d"], qe, *P["e"], *P["s"])
    qy = conv_s8(qs, *P["s"], *convs[4], *P["y"], 1, 1)
    for k, qv in [("c", qc), ("s", qs), ("y", qy)]:
        got, want = np.load(f"{tmp}/out/{k}.npy"), dequantize(qv, *P[k])
        assert got.shape == want.shape, (k, got.shape, want.shape)
        bad = np.flatnonzero(got.view(np.uint32) != want.view(np.uint32))
        assert bad.size == 0, (f"seed {seed} {H}x{W}{' pow2' if pow2 else ''}: output {k}: {bad.size} of {got.size} "
                               f"differ, first at {bad[0]}: {got.ravel()[bad[0]]!r} vs {want.ravel()[bad[0]]!r}")
    return qy


@test
def int8_bit_exact_against_numpy_reference():
    """Three random models and two with power-of-two scales (exact ties in
    every requantization); inputs with NaN, +-Inf, 1e30 and a denormal;
    every range narrower than the data.  Outputs y (Conv), s (Add), c
    (Concat) must be the same float32 bits."""
    for seed, H, W, pow2 in [(0, 8, 10, False), (1, 16, 12, False), (2, 6, 22, False), (3, 8, 8, True),
                             (4, 12, 10, True)]:
        with tempfile.TemporaryDirectory() as tmp:
            smallnet_case(seed, H, W, pow2, tmp)


# --- frames ----------------------------------------------------------------------------

DENOISE_LAYERS = {"color": ["color.R", "color.G", "color.B"], "albedo": ["albedo.R", "albedo.G", "albedo.B"],
                  "normal": ["normal.X", "normal.Y", "normal.Z"], "depth": ["depth.Z"], "roughness": ["roughness.Y"]}


def read_exr(path):
    import OpenImageIO as oiio  # python3-openimageio: independent of the project's reader
    inp = oiio.ImageInput.open(path)
    assert inp, f"cannot open {path}"
    spec = inp.spec()
    data = inp.read_image(format="float")
    attrs = {a.name: a.value for a in spec.extra_attribs}
    inp.close()
    return {n: np.ascontiguousarray(data[:, :, i]) for i, n in enumerate(spec.channelnames)}, attrs


def write_exr(path, channels):
    import OpenImageIO as oiio
    names = list(channels)
    h, w = channels[names[0]].shape
    spec = oiio.ImageSpec(w, h, len(names), "float")
    spec.channelnames = tuple(names)
    spec.attribute("compression", "none")
    out = oiio.ImageOutput.create(path)
    assert out.open(path, spec), oiio.geterror()
    assert out.write_image(np.stack([channels[n] for n in names], -1).astype(f32))
    out.close()


def denoise_tensors(channels, y0=0, x0=0, size=SIZE):
    return {k: np.stack([channels[c][y0:y0 + size, x0:x0 + size] for c in cs])[None].astype(f32)
            for k, cs in DENOISE_LAYERS.items()}


def tensors_to_channels(t):
    return {c: t[k][0, i] for k, cs in DENOISE_LAYERS.items() for i, c in enumerate(cs)}


_cache = {}


def denoise_crops(seq, y0=40, x0=40):
    """The 8 frames of a fixture sequence, cropped to 32x32, as input tensors."""
    key = ("crops", seq, y0, x0)
    if key not in _cache:
        files = sorted(glob.glob(os.path.join(DENOISE, seq, "*.exr")))
        assert len(files) == 8, files
        _cache[key] = [denoise_tensors(read_exr(f)[0], y0, x0) for f in files]
    return _cache[key]


def write_sequence(dirname, frames):
    os.makedirs(dirname, exist_ok=True)
    for i, t in enumerate(frames):
        write_exr(os.path.join(dirname, f"frame_{i:05d}.exr"), tensors_to_channels(t))
    return os.path.join(dirname, "*.exr")


def focus_tensors(path, y0=40, x0=40, size=SIZE):
    ch, attrs = read_exr(path)
    return {"color": np.stack([ch[c][y0:y0 + size, x0:x0 + size] for c in ["color.R", "color.G", "color.B"]])[None].astype(f32),
            "depth": ch["depth.Z"][y0:y0 + size, x0:x0 + size][None, None].astype(f32),
            "focus": np.full((1, 1, 1, 1), attrs["fovea.focus_distance"], f32),
            "aperture": np.full((1, 1, 1, 1), attrs["fovea.aperture_radius"], f32),
            # the whole frame's focal length in pixels: a crop keeps the pixel scale
            "focal_px": np.full((1, 1, 1, 1), ch["depth.Z"].shape[1] * attrs["fovea.focal_length_mm"] /
                                attrs["fovea.sensor_width_mm"], f32)}


def stack_tensors(path, y0=0, x0=0, size=SIZE):
    """A multifocal model's inputs from a focal-stack view: its optics are the header's."""
    ch, attrs = read_exr(path)
    return {"color": np.stack([ch[c][y0:y0 + size, x0:x0 + size] for c in ["color.R", "color.G", "color.B"]])[None].astype(f32),
            "depth": ch["depth.Z"][y0:y0 + size, x0:x0 + size][None, None].astype(f32),
            "aperture": np.full((1, 1, 1, 1), attrs["fovea.aperture_radius"], f32),
            "focal_px": np.full((1, 1, 1, 1), attrs["fovea.focal_px"], f32)}


def write_npy_frames(dirname, frames):
    for i, t in enumerate(frames):
        d = os.path.join(dirname, f"frame_{i:05d}")
        os.makedirs(d, exist_ok=True)
        for k, v in t.items():
            np.save(os.path.join(d, k + ".npy"), v.astype(f32))
    return os.path.join(dirname, "frame_*")


def run_sequence(model, frames, precision, qparams=None, tag="seq"):
    """Frames (dicts of input tensors) as .npy directories through `fovea run
    --frames`, recurrent state carried; returns each frame's outputs.  (.npy
    rather than EXR output: see exr_outputs_round_trip_exactly.)"""
    d = tempfile.mkdtemp(dir=TMP, prefix=tag)
    pattern = write_npy_frames(os.path.join(d, "in"), frames)
    r = ok(fovea("run", model, "--precision", precision, "--frames", pattern, "--out", os.path.join(d, "out"),
                 *(["--qparams", qparams] if qparams else [])))
    outs = []
    for f in sorted(glob.glob(os.path.join(d, "out", "frame_*"))):
        outs.append({os.path.basename(n)[:-4]: np.load(n) for n in glob.glob(os.path.join(f, "*.npy"))})
    shutil.rmtree(d)
    assert len(outs) == len(frames), (len(outs), len(frames))
    return outs, r.stdout


def calibrated(model, method="percentile"):
    """A .fvq for a zoo model, calibrated here on 32x32 crops of the
    calibration fixtures (the committed model as it is now)."""
    key = ("fvq", model, method)
    if key in _cache:
        return _cache[key]
    out = os.path.join(TMP, f"{model}_{method}.fvq")
    if model == "deepfocus":
        frames = [focus_tensors(f) for v in ["09101", "09102"] for f in sorted(glob.glob(f"{FOCUS}/view_{v}_f*.exr"))]
        pattern = write_npy_frames(os.path.join(TMP, "focus_calib"), frames)
    elif model == "multifocal":  # one fixture stack: calibrated on its top-left crops, measured on the bottom-right
        frames = [stack_tensors(f) for f in sorted(glob.glob(f"{DISPLAY}/stack_09201_f*.exr"))]
        pattern = write_npy_frames(os.path.join(TMP, "stack_calib"), frames)
    else:
        for seq in ["seq_09001", "seq_09002"]:
            write_sequence(os.path.join(TMP, "denoise_calib", seq), denoise_crops(seq))
        pattern = os.path.join(TMP, "denoise_calib", "seq_*", "*.exr")
    r = ok(fovea("calibrate", zoo(model), "--frames", pattern, "--method", method, "-o", out))
    _cache[key] = out
    _cache[("stdout", model, method)] = r.stdout
    return out


def run_inputs(model, inputs, precision, qparams=None, tag="run"):
    """One frame through `fovea run --input`; returns every output by name."""
    d = tempfile.mkdtemp(dir=TMP, prefix=tag)
    args = ["run", model, "--precision", precision, "--out", os.path.join(d, "out")]
    if qparams:
        args += ["--qparams", qparams]
    for k, v in inputs.items():
        np.save(os.path.join(d, k + ".npy"), np.asarray(v, f32))
        args += ["--input", f"{k}={d}/{k}.npy"]
    r = ok(fovea(*args))
    outs = {os.path.basename(f)[:-4]: np.load(f) for f in glob.glob(os.path.join(d, "out", "*.npy"))}
    shutil.rmtree(d)
    return outs, r.stdout


def tonemap(x):
    """docs/numerics.md: (x/(1+x))^(1/2.2) of x >= 0 (host_tools/metrics.c: <= 0 is 0, +Inf is 1)."""
    x = np.asarray(x, np.float64)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        t = np.where(x > 0, (np.where(np.isinf(x), 1.0, x / (1 + x))) ** (1 / 2.2), 0.0)
    return np.where(np.isnan(x), np.nan, t)


def psnr(a, b, mask=None):
    """Tone-mapped PSNR, peak 1; a NaN or Inf counts as the worst error (1), as fovea debug does."""
    d = tonemap(a) - tonemap(b)
    d = np.where(np.isfinite(d), d, 1.0) ** 2
    if mask is not None:
        d = d[np.broadcast_to(mask, d.shape)]
    mse = float(np.mean(d))
    return float("inf") if mse == 0 else -10 * np.log10(mse)


# --- .fvq files ------------------------------------------------------------------------

def parse_fvq(path):
    lines = open(path).read().splitlines()
    assert lines[0] == "fovea-qparams 1" and lines[-1] == "end", lines[:2] + lines[-1:]
    head = dict(l.split(" ", 1) for l in lines[1:6])
    ranges = {}
    for l in lines:
        if l.startswith("range "):
            _, name, lo, hi = l.split()
            ranges[name] = (float(lo), float(hi))
    return head, ranges, lines


@test
def every_calibration_method_writes_a_valid_file_that_runs():
    """minmax, percentile, mse and entropy on rdae8 and DeepFocus: the header
    names the model, its sha256 (hashlib's), the method and the frame count;
    every range is finite with lo <= hi, and the clipping methods choose
    ranges inside minmax's; int8 runs with the file on an evaluation frame and
    gives finite output within 20 dB of float (a sanity floor: the per-method
    figures are in docs/quantization-results.md)."""
    frame = denoise_crops("seq_09003")[0]
    focus = focus_tensors(sorted(glob.glob(f"{FOCUS}/view_09103_f*.exr"))[0])
    for model, inputs, nframes in [("rdae8", frame, 16), ("deepfocus", focus, 4)]:
        onnx_path = zoo(model)
        sha = hashlib.sha256(open(onnx_path, "rb").read()).hexdigest()
        ref, _ = run_inputs(onnx_path, inputs, "fp32")
        mm = None
        for method in ["minmax", "percentile", "mse", "entropy"]:
            path = calibrated(model, method)
            head, ranges, lines = parse_fvq(path)
            assert head == {"model": model + ".onnx", "sha256": sha, "method": method, "frames": str(nframes),
                            "precision": "int8"}, head
            assert len(ranges) > 10, f"{model} {method}: only {len(ranges)} ranges"
            for name, (lo, hi) in ranges.items():
                assert np.isfinite(lo) and np.isfinite(hi) and lo <= hi, (model, method, name, lo, hi)
            if method == "minmax":
                mm = ranges
            else:
                assert set(ranges) == set(mm), set(ranges) ^ set(mm)
                for name, (lo, hi) in ranges.items():
                    tol = 1e-6 * max(1.0, abs(mm[name][0]), abs(mm[name][1]))
                    assert lo >= mm[name][0] - tol and hi <= mm[name][1] + tol, (model, method, name, (lo, hi), mm[name])
            got, _ = run_inputs(onnx_path, inputs, "int8", path)
            assert np.all(np.isfinite(got["color_out"])), (model, method)
            p = psnr(got["color_out"], ref["color_out"])
            print(f"  {model} {method}: int8 {p:.2f} dB on one evaluation frame")
            assert p >= 20.0, f"{model} {method}: int8 {p:.2f} dB"


@test
def a_file_for_another_model_is_refused():
    q8 = calibrated("rdae8")
    for cmd in [["run", zoo("rdae16"), "--precision", "int8", "--qparams", q8,
                 "--frames", os.path.join(DENOISE, "seq_09003", "frame_000.exr"), "--out", os.path.join(TMP, "x")],
                ["debug", zoo("rdae16"), "--qparams", q8, "--frames",
                 os.path.join(DENOISE, "seq_09003", "frame_000.exr")]]:
        r = fovea(*cmd)
        assert_clean_failure(r, q8)
        assert "another model" in r.stderr, r.stderr
    # the same model with one weight changed: the hash tells them apart
    with tempfile.TemporaryDirectory() as tmp:
        torch.manual_seed(0)
        net = SmallNet().eval()
        x = torch.randn(1, 3, 8, 8)
        a, b = os.path.join(tmp, "a.onnx"), os.path.join(tmp, "b.onnx")
        torch.onnx.export(net, (x,), a, input_names=["x"], output_names=["y", "s", "c"], opset_version=13)
        with torch.no_grad():
            net.c5.bias[0] += 1e-3
        torch.onnx.export(net, (x,), b, input_names=["x"], output_names=["y", "s", "c"], opset_version=13)
        q = os.path.join(tmp, "a.fvq")
        write_fvq(q, a, {"x": (-1, 1)})
        np.save(os.path.join(tmp, "x.npy"), x.numpy())
        r = fovea("run", b, "--precision", "int8", "--qparams", q, "--input", f"x={tmp}/x.npy", "--out", tmp + "/o")
        assert_clean_failure(r, q)
        assert not os.path.exists(os.path.join(tmp, "o", "y.npy"))


@test
def truncated_and_garbage_files_fail_cleanly():
    """Every prefix cut at line boundaries and inside lines, random byte
    changes, binary junk, an EXR, an empty file, a directory, a missing
    file, a NUL byte, a 5000-character line: either a clean one-line error
    naming the file, or (a changed digit) a run with finite output."""
    q = calibrated("rdae8")
    src = open(q, "rb").read()
    model = zoo("rdae8")
    frame = os.path.join(DENOISE, "seq_09003", "frame_000.exr")
    with tempfile.TemporaryDirectory() as tmp:
        bad = os.path.join(tmp, "bad.fvq")

        def run_bad():
            return fovea("run", model, "--precision", "int8", "--qparams", bad, "--frames", frame, "--out", tmp + "/o")

        nl = [i + 1 for i, c in enumerate(src) if c == 10]
        cuts = sorted(set([0, 1, 5, 14, 15, 20] + nl[:8] + nl[len(nl) // 2:len(nl) // 2 + 2] + nl[-3:-1] +
                          [nl[4] + 7, nl[len(nl) // 2] + 20, len(src) - 4, len(src) - 2]))
        for cut in cuts:
            if cut >= len(src):
                continue
            open(bad, "wb").write(src[:cut])
            r = run_bad()
            assert_clean_failure(r, "bad.fvq")
        rng = np.random.default_rng(5)
        for trial in range(24):
            b = bytearray(src)
            for i in rng.integers(0, len(b), 3):
                b[i] = int(rng.integers(0, 256))
            open(bad, "wb").write(bytes(b))
            r = run_bad()
            assert r.returncode >= 0, f"signal {-r.returncode}"
            if r.returncode:
                assert_clean_failure(r, "bad.fvq")
            else:
                got, _ = read_exr(os.path.join(tmp, "o", "frame_000.exr"))
                assert all(np.all(np.isfinite(v)) for v in got.values())
        for junk in [b"", b"\x00" * 64, bytes(rng.integers(0, 256, 4096, dtype=np.uint8)), open(frame, "rb").read(),
                     src.replace(b"\nrange ", b"\nrange\x00", 1), src.replace(b"\nend", b"\n" + b"x" * 5000 + b"\nend"),
                     src.replace(b"fovea-qparams 1", b"fovea-qparams 2"), src.replace(b"\nend\n", b"\n"),
                     src.replace(b"range color ", b"range no_such_tensor ", 1),
                     src.replace(b"\nend", b"\nrange color 1 -1\nend"), src.replace(b"\nend", b"\nrange color nan 1\nend"),
                     src.replace(b"\nend", b"\nrange color 0 inf\nend"), src.replace(b"\nend", b"\nnode nope s8\nend")]:
            open(bad, "wb").write(junk)
            assert_clean_failure(run_bad(), "bad.fvq")
        os.remove(bad)
        assert_clean_failure(run_bad(), "bad.fvq")
        os.mkdir(bad)
        assert_clean_failure(run_bad(), "bad.fvq")


# --- hard frames -------------------------------------------------------------------------

def zoo(name):
    """A copy of the zoo model taken at first use: one run of this file sees one
    version of it even while models/ is being re-exported."""
    path = os.path.join(TMP, "models", name + ".onnx")
    if not os.path.exists(path):
        os.makedirs(os.path.dirname(path), exist_ok=True)
        shutil.copyfile(os.path.join(MODELS, name + ".onnx"), path + ".tmp")
        os.replace(path + ".tmp", path)
    return path


def eval_frames():
    """One evaluation frame of each model (not used for calibration)."""
    if "eval" not in _cache:
        _cache["eval"] = {"rdae8": denoise_crops("seq_09003")[0],
                          "deepfocus": focus_tensors(sorted(glob.glob(f"{FOCUS}/view_09103_f*.exr"))[0])}
    return _cache["eval"]


def outputs(model, inputs, key):
    """color_out of fp32, int8 (this file's calibration) and fp16, cached by case."""
    k = ("out", model, key)
    if k not in _cache:
        _cache[k] = {p: run_inputs(zoo(model), inputs, p, calibrated(model) if p == "int8" else None, tag=p)[0]["color_out"]
                     for p in ["fp32", "int8", "fp16"]}
    return _cache[k]


def clean_int8_psnr(model):
    o = outputs(model, eval_frames()[model], "clean")
    return psnr(o["int8"], o["fp32"])


def int8_floor(model):
    """A frame no harder than a real one: the issue's 35 dB or the model's own
    int8 figure on the clean evaluation frame, whichever is lower, less 6 dB."""
    return min(INT8_TARGET, clean_int8_psnr(model)) - 6.0


# --- fixed quality floors (tests/quality_floors.tsv) -------------------------------------
#
# zoo    MODEL PRECISION fixture   FLOOR  MEASURED: the tone-mapped PSNR against fp32 of
#        the model's own fixture frames (denoisers: the 8 frames of seq_09003 as one
#        recurrent sequence; DeepFocus: both views of 09103), cropped to 32x32 as
#        everywhere in this file, int8 with this file's calibration (percentile on the
#        calibration fixtures), fp16, and mixed at MIXED_BUDGET.  A figure more than
#        FLOOR_SLACK below its floor fails.  The floor is the figure measured when the
#        file was written: it changes with a model (or a numerics change), and the
#        commit says why.
# hard   MODEL PRECISION CASE      FLOOR  MEASURED: each hard-frame case below; the floor
#        is absolute: the figure measured then less HARD_MARGIN, never below the bar the
#        test had before (relative to the build's own clean figure, or a fixed one).
# A figure with no line fails too.  To rewrite the file (after a model change):
#   FV_QUALITY_FLOORS_OUT=tests/quality_floors.tsv /usr/bin/python3 tests/py/test_quant.py
FLOORS_FILE = os.path.join(ROOT, "tests", "quality_floors.tsv")
FLOOR_SLACK = 0.5
HARD_MARGIN = 2.0
MIXED_BUDGET = 45.0  # dB on the calibration frames: calibrate --budget-psnr for the mixed figure
_measured = {}       # (kind, model, precision, case) -> (measured, floor to write)


def load_floors(path=FLOORS_FILE):
    floors = {}
    if not os.path.exists(path):
        return floors
    for n, line in enumerate(open(path), 1):
        if not line.strip() or line.startswith("#"):
            continue
        f = line.rstrip("\n").split("\t")
        assert len(f) == 6 and f[0] in ("zoo", "hard"), f"{path}:{n}: expected 6 tab-separated fields: {line!r}"
        floors[tuple(f[:4])] = float(f[4])
    return floors


FLOORS = load_floors()


def write_floors(path):
    rows = sorted(_measured.items())
    with open(path + ".tmp", "w") as f:
        f.write("# Fixed quality floors, dB of tone-mapped PSNR against fp32 (tests/py/test_quant.py,\n"
                "# \"fixed quality floors\", says what each line measures and how it is rewritten).\n"
                f"# zoo: fails below floor - {FLOOR_SLACK}; hard: floor = max(earlier bar, measured - {HARD_MARGIN}).\n"
                "# kind\tmodel\tprecision\tcase\tfloor\tmeasured\n")
        for (kind, model, prec, case), (got, floor) in rows:
            f.write(f"{kind}\t{model}\t{prec}\t{case}\t{floor:.2f}\t{got:.2f}\n")
    os.replace(path + ".tmp", path)


def floor_miss(kind, model, precision, case, got, floors=None):
    """None when `got` meets the committed floor, else the failure's line."""
    floors = FLOORS if floors is None else floors
    floor = floors.get((kind, model, precision, case))
    if floor is None:
        return f"{kind} {model} {precision} {case}: {got:.2f} dB, no floor in {FLOORS_FILE}"
    need = floor - FLOOR_SLACK if kind == "zoo" else floor
    if not got >= need:  # NaN fails too
        return f"{kind} {model} {precision} {case}: {got:.2f} dB < {need:.2f} (floor {floor:.2f})"
    return None


def hard_check(model, precision, case, got, old_bar, bad):
    """A hard case against its absolute floor; returns the floor (for the print)."""
    _measured[("hard", model, precision, case)] = (got, max(old_bar, got - HARD_MARGIN))
    miss = floor_miss("hard", model, precision, case, got)
    if miss:
        bad.append(miss)
    return FLOORS.get(("hard", model, precision, case), float("nan"))


def zoo_all():
    """Every zoo model but those with their own suite (test_codegen.OWN_SUITE:
    lightfield, tests/py/test_lightfield.py)."""
    return sorted(n for n in (os.path.basename(p)[:-5] for p in glob.glob(os.path.join(MODELS, "*.onnx")))
                  if n != "lightfield")


def fixture_frames(model):
    """The fixture frames a zoo figure is measured on (not used for calibration)."""
    if model == "deepfocus":
        return [focus_tensors(f) for f in sorted(glob.glob(f"{FOCUS}/view_09103_f*.exr"))]
    if model == "multifocal":
        return [stack_tensors(f, 32, 32) for f in sorted(glob.glob(f"{DISPLAY}/stack_09201_f*.exr"))]
    return denoise_crops("seq_09003")


def calibrated_mixed(model):
    key = ("fvq", model, "mixed")
    if key not in _cache:
        calibrated(model)  # writes the calibration frames
        if model in ("deepfocus", "multifocal"):
            pattern = os.path.join(TMP, "focus_calib" if model == "deepfocus" else "stack_calib", "frame_*")
        else:
            pattern = os.path.join(TMP, "denoise_calib", "seq_*", "*.exr")
        out = os.path.join(TMP, f"{model}_mixed.fvq")
        ok(fovea("calibrate", zoo(model), "--frames", pattern, "--budget-psnr", f"{MIXED_BUDGET:.2f}", "-o", out))
        _cache[key] = out
    return _cache[key]


def image_output(outputs):
    """The image a zoo model makes: color_out, or a multifocal model's planes."""
    return outputs["planes"] if "planes" in outputs else outputs["color_out"]


def zoo_figure(model, precision, qparams=None):
    """PSNR of `precision` against fp32 on the model's fixture frames (one
    recurrent sequence), with the given .fvq or this file's calibration."""
    frames = fixture_frames(model)
    k = ("fixture", model, "fp32")
    if k not in _cache:
        _cache[k] = np.concatenate([image_output(o) for o in run_sequence(zoo(model), frames, "fp32", tag="fx")[0]])
    if qparams is None and precision != "fp16":
        qparams = calibrated(model) if precision == "int8" else calibrated_mixed(model)
    got = np.concatenate([image_output(o) for o in run_sequence(zoo(model), frames, precision, qparams, tag="fx")[0]])
    return psnr(got, _cache[k])


@test
def zoo_quality_stays_at_its_fixed_floors():
    """Every zoo model in int8, fp16 and mixed, against fp32 on its fixture
    frames, at least its floor in tests/quality_floors.tsv less 0.5 dB (see
    "fixed quality floors" above); every zoo model has its three lines."""
    bad = []
    for model in zoo_all():
        for precision in ["int8", "fp16", "mixed"]:
            got = zoo_figure(model, precision)
            _measured[("zoo", model, precision, "fixture")] = (got, got)
            floor = FLOORS.get(("zoo", model, precision, "fixture"), float("nan"))
            print(f"  {model} {precision}: {got:.2f} dB (floor {floor:.2f})")
            miss = floor_miss("zoo", model, precision, "fixture", got)
            if miss:
                bad.append(miss)
    assert not bad, "\n".join(bad)


@test
def a_perturbed_fvq_fails_the_floor_check():
    """The floor check catches a real loss: rdae8's .fvq with one range
    scaled by 8 (/Conv_4_output_0: its int8 grid 8 times coarser, the file
    otherwise valid; 6.5 dB lost when this test was written, where the first
    convolutions' ranges barely matter) loses at least 1 dB on the fixture
    frames, and floor_miss reports it against the committed floor."""
    q = calibrated("rdae8")
    lines = open(q).read().splitlines()
    i = next(j for j, l in enumerate(lines) if l.startswith("range /Conv_4_output_0 "))
    _, name, lo, hi = lines[i].split()
    lines[i] = f"range {name} {float(lo) * 8:.9g} {float(hi) * 8:.9g}"
    bad_q = os.path.join(TMP, "rdae8_perturbed.fvq")
    with open(bad_q, "w") as f:
        f.write("\n".join(lines) + "\n")
    good, worse = zoo_figure("rdae8", "int8"), zoo_figure("rdae8", "int8", bad_q)
    print(f"  rdae8 int8: {good:.2f} dB; {name} range x8: {worse:.2f} dB")
    assert good - worse >= 1.0, (good, worse)
    assert floor_miss("zoo", "rdae8", "int8", "fixture", good) is None, floor_miss("zoo", "rdae8", "int8", "fixture", good)
    miss = floor_miss("zoo", "rdae8", "int8", "fixture", worse)
    assert miss and "rdae8 int8" in miss, miss


def variant(model, **changes):
    """The evaluation frame with some inputs replaced (a value, or a function of the tensor)."""
    d = {k: v.copy() for k, v in eval_frames()[model].items()}
    for k, v in changes.items():
        d[k] = (v(d[k]) if callable(v) else np.broadcast_to(np.asarray(v, f32), d[k].shape)).astype(f32).copy()
    return d


def fill(value, region=(slice(None), slice(None))):
    def f(t):
        t = t.copy()
        t[0, :, region[0], region[1]] = value
        return t
    return f


FIREFLY_PIXELS = ([3, 17, 25], [4, 20, 9])
BLOCK = (slice(5, 9), slice(7, 12))          # a 4x5 block of bad pixels
OUTSIDE = np.ones((1, 1, SIZE, SIZE), bool)  # the pixels at least 4 away from the block
OUTSIDE[..., 1:13, 3:16] = False


def firefly(t):
    t = t.copy()
    m = float(t.mean())
    for c in range(t.shape[1]):
        t[0, c][FIREFLY_PIXELS] = 1e4 * m
    return t


@test
def uniform_and_extreme_frames_track_float():
    """All-black, all-white (colour 1; the denoiser's albedo 1 too), denormal
    (1e-40 colour; the denoiser's roughness 1e-42) frames and extreme depth (1e-6 and 1e10 in a block; 1e10
    everywhere: sky): every output finite; fp16 >= 55 dB against float (the
    issue's target: binary16 keeps 11 bits on values far below 65504); int8 >=
    int8_floor(model) (these stay inside, or at the bottom of, the calibrated
    ranges, so they are no harder than a real frame).  DeepFocus at depth 1e10
    everywhere (CoC just past its calibrated range) and at 1e-6 in a block
    (clipped to 5 cm: a CoC about 30 times the calibrated maximum, which int8
    clamps by design) get only the fp16 bound and a 5 dB int8 floor (the
    test prints what int8 reaches)."""
    common = {"black": dict(color=0.0), "near block": dict(depth=fill(1e-6, BLOCK)),
              "sky block": dict(depth=fill(1e10, BLOCK)), "sky": dict(depth=1e10)}
    cases = {"rdae8": dict(common, white=dict(color=1.0, albedo=1.0), denormal=dict(color=1e-40, roughness=1e-42)),
             "deepfocus": dict(common, white=dict(color=1.0), denormal=dict(color=1e-40))}
    bad = []
    for model in ["rdae8", "deepfocus"]:
        floor = int8_floor(model)
        for name, change in cases[model].items():
            o = outputs(model, variant(model, **change), name)
            for p in o:
                if not np.all(np.isfinite(o[p])):
                    bad.append(f"{model} {name}: {p} output not finite")
            p8, p16 = psnr(o["int8"], o["fp32"]), psnr(o["fp16"], o["fp32"])
            ood = model == "deepfocus" and name in ("near block", "sky")
            need8 = hard_check(model, "int8", "extreme/" + name.replace(" ", "_"), p8, 5.0 if ood else floor, bad)
            print(f"  {model} {name}: int8 {p8:.1f} dB (floor {need8:.1f}), fp16 {p16:.1f} dB")
            if p16 < FP16_TARGET:
                bad.append(f"{model} {name}: fp16 {p16:.1f} dB < {FP16_TARGET}")
    assert not bad, "\n".join(bad)


@test
def fireflies_clamp_in_int8_and_pass_through_fp16():
    """Three pixels at 10^4 times the mean colour.  int8 clamps them at the top
    of the calibrated range (docs/numerics.md), so it does not follow float
    there; the bound is that the clamp protects the frame: int8's output is at
    least as close to float on the frame without fireflies as float's own
    output is (float spreads the firefly through the network).  fp16 has the
    range to follow float: >= 55 dB.  All outputs finite."""
    bad = []
    for model in ["rdae8", "deepfocus"]:
        o = outputs(model, variant(model, color=firefly), "firefly")
        clean = outputs(model, eval_frames()[model], "clean")["fp32"]
        mask = np.ones((1, 1, SIZE, SIZE), bool)
        mask[0, 0][FIREFLY_PIXELS] = False  # the fireflies themselves (DeepFocus adds its input colour)
        p8_clean, pf_clean = psnr(o["int8"], clean, mask), psnr(o["fp32"], clean, mask)
        p16 = psnr(o["fp16"], o["fp32"])
        print(f"  {model}: against the frame without fireflies: int8 {p8_clean:.1f} dB, float {pf_clean:.1f} dB; "
              f"int8 vs float {psnr(o['int8'], o['fp32']):.1f} dB; fp16 vs float {p16:.1f} dB")
        if not all(np.all(np.isfinite(v)) for v in o.values()):
            bad.append(f"{model}: output not finite")
        if p8_clean < pf_clean - 1.0:
            bad.append(f"{model}: int8 {p8_clean:.1f} dB from the clean frame, float {pf_clean:.1f}")
        if p16 < FP16_TARGET:
            bad.append(f"{model}: fp16 {p16:.1f} dB < {FP16_TARGET}")
    assert not bad, "\n".join(bad)


def nonfinite_cases():
    for model in ["rdae8", "deepfocus"]:
        for layer, t in eval_frames()[model].items():
            for v in [np.nan, np.inf, -np.inf]:
                change = fill(v) if t.size == 1 else fill(v, BLOCK)
                yield model, layer, v, t.size == 1, variant(model, **{layer: change})


SCALAR_FLOOR = 10.0  # a NaN focus or aperture changes every pixel: only "not wrecked" is asked


def nonfinite_report(precision, values):
    """Each case's output against float on the frame without the bad values,
    on the pixels at least 4 away from the block (the whole frame for a
    scalar input); returns what misses its floor."""
    bad = []
    for model, layer, v, scalar, inputs in nonfinite_cases():
        if not any(v is w or v == w for w in values):
            continue
        o = outputs(model, inputs, f"{layer}={v}")
        c = outputs(model, eval_frames()[model], "clean")
        x = o[precision]
        where = np.broadcast_to(np.ones_like(OUTSIDE) if scalar else OUTSIDE, x.shape)
        old_bar = SCALAR_FLOOR if scalar else int8_floor(model) if precision == "int8" else \
            min(FP16_TARGET, psnr(c["fp16"], c["fp32"])) - 6.0
        p = psnr(x, c["fp32"], where)
        floor = hard_check(model, precision, f"nonfinite/{layer}={v}", p, old_bar, bad)
        print(f"  {model} {layer}={v}: {precision} {p:.1f} dB (floor {floor:.1f}) from float on the clean frame "
              f"{'(whole frame)' if scalar else 'away from the block'}; float itself {psnr(o['fp32'], c['fp32'], where):.1f}")
        if not np.all(np.isfinite(x[where])):
            bad.append(f"{model} {layer}={v}: {precision} output not finite away from the bad pixels")
    return bad


@test
def nan_and_inf_inputs_stay_local_in_int8():
    """NaN, +Inf, -Inf in a 4x5 block of each input layer (or in the scalar
    focus / aperture of DeepFocus).  The float reference is no yardstick (NaN
    and Inf spread through every convolution after it), so int8 is compared
    with float on the frame without them, on the pixels at least 4 away from
    the block: there it must be as good as on a real frame (int8_floor) and
    finite.  The int8 edge (NaN -> 0, Inf clamped to the calibrated range)
    keeps the damage to the block.  A bad scalar reaches every pixel: floor
    10 dB on the whole frame (int8 then renders the frame with CoC 0)."""
    bad = nonfinite_report("int8", [np.nan, np.inf, -np.inf])
    assert not bad, "\n".join(bad)


@test
def nan_and_inf_inputs_give_finite_output():
    """The same frames: every int8 and fp16 output value finite, the bad
    pixels included (the issue: "int8 and fp16 outputs finite")."""
    bad = []
    for model, layer, v, scalar, inputs in nonfinite_cases():
        o = outputs(model, inputs, f"{layer}={v}")
        for p in ["int8", "fp16"]:
            n = int(np.sum(~np.isfinite(o[p])))
            if n:
                bad.append(f"{model} {layer}={v}: {p}: {n} of {o[p].size} output values not finite")
    assert not bad, "\n".join(bad)


@test
def nan_inputs_stay_local_in_fp16():
    """NaN in a block of each input layer (or a NaN scalar), fp16, with the
    bounds of the int8 test: floor = fp16's own clean-frame figure (capped at
    55 dB) less 6 dB away from the block, 10 dB for a scalar.  (+-Inf are
    left out here: docs/numerics.md has fp16 saturate them at +-65504, which
    then spreads as large finite values; nan_and_inf_inputs_give_finite_output
    covers them.)"""
    bad = nonfinite_report("fp16", [np.nan])
    assert not bad, "\n".join(bad)


@test
def zero_range_calibration_runs():
    """Calibrated on constant frames (black colour, constant G-buffer): many
    tensors get a zero range (1/256 per docs/numerics.md).  The file is valid,
    int8 on the same frame is finite and >= 35 dB (the data is exactly the
    calibrated range), and a real frame with these ranges is finite."""
    with tempfile.TemporaryDirectory() as tmp:
        const = {k: np.full_like(v, 0.5) for k, v in eval_frames()["rdae8"].items()}
        const["color"][:] = 0
        const["normal"][:] = 0
        pattern = write_sequence(os.path.join(tmp, "seq"), [const, const])
        q = os.path.join(tmp, "const.fvq")
        ok(fovea("calibrate", zoo("rdae8"), "--frames", pattern, "-o", q))
        _, ranges, _ = parse_fvq(q)
        zero = [n for n, (lo, hi) in ranges.items() if lo == hi]
        assert "color" in zero and len(zero) >= 5, zero
        ref = run_inputs(zoo("rdae8"), const, "fp32")[0]["color_out"]
        got = run_inputs(zoo("rdae8"), const, "int8", q)[0]["color_out"]
        assert np.all(np.isfinite(got))
        assert psnr(got, ref) >= INT8_TARGET, psnr(got, ref)
        got = run_inputs(zoo("rdae8"), eval_frames()["rdae8"], "int8", q)[0]["color_out"]
        assert np.all(np.isfinite(got))


@test
def one_poisoned_frame_does_not_poison_the_sequence():
    """Eight frames of seq_09003 (32x32); frame 2 has NaN in a block of the
    normals (int8 and fp16), or +Inf in a block of the roughness (int8).
    From frame 4 on, every frame's output must again be within the
    clean-sequence floor (the lower of the target and the worst clean frame,
    less 6 dB) of float on the clean sequence: recurrent state must not carry
    the poison."""
    frames = denoise_crops("seq_09003")
    bad = []

    def run_seq(seq, precision):
        outs, _ = run_sequence(zoo("rdae8"), seq, precision, calibrated("rdae8") if precision == "int8" else None)
        return [o["color_out"] for o in outs]
    clean = {p: run_seq(frames, p) for p in ["fp32", "int8", "fp16"]}
    floors = {"int8": min(INT8_TARGET, min(psnr(a, b) for a, b in zip(clean["int8"], clean["fp32"]))) - 6,
              "fp16": min(FP16_TARGET, min(psnr(a, b) for a, b in zip(clean["fp16"], clean["fp32"]))) - 6}
    for layer, value in [("normal", np.nan), ("roughness", np.inf)]:
        seq = [{k: v.copy() for k, v in f.items()} for f in frames]
        seq[2][layer][0, :, BLOCK[0], BLOCK[1]] = value
        for p in ["int8", "fp16"] if np.isnan(value) else ["int8"]:  # fp16 saturates Inf (see above)
            got = run_seq(seq, p)
            assert len(got) == len(clean["fp32"]) == 8, (len(got), len(clean["fp32"]))
            ps = [psnr(a, b) for a, b in zip(got, clean["fp32"])]
            floor = hard_check("rdae8", p, f"poison/{layer}={value}", min(ps[4:]), floors[p], bad)
            print(f"  {layer}={value} at frame 2: {p} per frame " + " ".join(f"{x:.1f}" for x in ps) +
                  f" (floor {floor:.1f} from frame 4)")
            if not all(np.all(np.isfinite(g)) for g in got):
                bad.append(f"{layer}={value}: {p} output not finite")
    assert not bad, "\n".join(bad)


def denoise_out(path):
    ch, _ = read_exr(path)
    return np.stack([ch[c] for c in ["color.R", "color.G", "color.B"]])[None]


# --- tiny models for the limits -----------------------------------------------------------

def export_tiny(net, x, tmp, name):
    path = os.path.join(tmp, name + ".onnx")
    torch.onnx.export(net.eval(), (x,), path, input_names=["x"], output_names=["y"], opset_version=13)
    return path


def npy_frames(tmp, arrays):
    return write_npy_frames(os.path.join(tmp, "frames"), [{"x": a} for a in arrays])


def f16_round(v):
    """binary16 round to nearest even (numpy), saturated at +-65504 as fovea's fp16 storage."""
    with np.errstate(over="ignore"):
        h = np.asarray(v, np.float32).astype(np.float16).astype(np.float32)
    return np.where(np.isinf(h), np.sign(h) * f32(65504), h).astype(f32)


@test
def fp16_overflow_is_reported_and_saturates():
    """y = 1000 x, out = 0.001 y on x in [0, 100]: y reaches 1e5, past
    binary16's 65504.  calibrate names y and its 1e5 (stdout and the .fvq's
    f16-overflow line); fp16 output is exactly what binary16 storage with fp32
    products gives (computed here with numpy float16: x and the weights
    rounded, y rounded and saturated at 65504, out rounded) and debug reports
    the saturated count; int8 is within 2 output steps (100/255 each: one for
    x's rounding carried through, one for out's) of float."""
    class Big(nn.Module):
        def __init__(self):
            super().__init__()
            self.a, self.b = nn.Conv2d(1, 1, 1, bias=False), nn.Conv2d(1, 1, 1, bias=False)
            with torch.no_grad():
                self.a.weight.fill_(1000.0)
                self.b.weight.fill_(1e-3)

        def forward(self, x):
            return self.b(self.a(x))

    x = np.linspace(0, 100, 64, dtype=f32).reshape(1, 1, 8, 8)
    with tempfile.TemporaryDirectory() as tmp:
        path = export_tiny(Big(), torch.from_numpy(x), tmp, "big")
        import onnx
        y_name = onnx.load(path).graph.node[0].output[0]
        frames = npy_frames(tmp, [x])
        q = os.path.join(tmp, "big.fvq")
        r = ok(fovea("calibrate", path, "--frames", frames, "--method", "minmax", "-o", q))
        assert f'"{y_name}"' in r.stdout and "100000" in r.stdout and "65504" in r.stdout, r.stdout
        assert f"f16-overflow {y_name} 100000" in open(q).read(), open(q).read()
        ref, _ = run_inputs(path, {"x": x}, "fp32")
        got, out = run_inputs(path, {"x": x}, "fp16")
        y16 = f16_round(f16_round(x) * f32(1000.0))
        want = f16_round(y16 * f16_round(f32(1e-3)))
        assert np.array_equal(got["y"].view(np.uint32), want.view(np.uint32)), (got["y"].ravel(), want.ravel())
        nsat = int(np.sum(f16_round(x) * 1000.0 >= 65520))
        assert nsat > 0 and np.all(np.isfinite(got["y"]))
        r = ok(fovea("debug", path, "--qparams", q, "--frames", frames))
        assert f"fp16: {nsat} values saturated" in r.stdout, r.stdout
        i8, _ = run_inputs(path, {"x": x}, "int8", q)
        err = float(np.max(np.abs(i8["y"] - ref["y"])))
        assert err <= 2 * 100 / 255, err


@test
def bias_past_the_accumulator_is_reported():
    """docs/numerics.md: the int8 bias is clamped to +-2^30 at scale_in *
    scale_w, "a bias that needs more is reported by the calibrator".  A 3x3
    conv with weights up to 0.01, bias 1 and an input in [0, 1e-4] needs
    1 / (1e-4/255 * 0.01/127) ~ 3e10 > 2^30: calibrate must name the layer
    and its bias (int8 is then off by ~0.97 of the output's 1.0)."""
    torch.manual_seed(3)
    conv = nn.Conv2d(1, 1, 3, padding=1)
    with torch.no_grad():
        conv.weight.uniform_(-0.01, 0.01)
        conv.weight[0, 0, 1, 1] = 0.01
        conv.bias.fill_(1.0)
    x = (np.random.default_rng(0).random((1, 1, 8, 8)) * 1e-4).astype(f32)
    x[0, 0, 0, 0] = 1e-4
    with tempfile.TemporaryDirectory() as tmp:
        path = export_tiny(conv, torch.from_numpy(x), tmp, "bias")
        import onnx
        node = onnx.load(path).graph.node[0].name
        q = os.path.join(tmp, "bias.fvq")
        r = ok(fovea("calibrate", path, "--frames", npy_frames(tmp, [x]), "--method", "minmax", "-o", q))
        ref, _ = run_inputs(path, {"x": x}, "fp32")
        i8, _ = run_inputs(path, {"x": x}, "int8", q)
        print(f"  int8 max error {np.max(np.abs(i8['y'] - ref['y'])):.3f} on outputs near {ref['y'].mean():.3f}")
        said = r.stdout + r.stderr
        assert node in said and "bias" in said, f"calibrate did not report the bias of {node}: {said!r}"


@test
def too_many_taps_are_refused_by_name():
    """K = in_c * k_h * k_w <= 32768 (the accumulator bound): a 2048-channel
    4x4 conv (exactly 32768) runs in int8 within 6 sigma of its rounding
    errors (from the scales, see below); a
    4096-channel 3x3 conv (36864) is refused with one line naming the layer;
    fp32 and fp16 still run it."""
    with tempfile.TemporaryDirectory() as tmp:
        for cin, k, fits in [(2048, 4, True), (4096, 3, False)]:
            torch.manual_seed(cin)
            conv = nn.Conv2d(cin, 2, k)
            x = np.random.default_rng(cin).random((1, cin, k, k)).astype(f32)
            path = export_tiny(conv, torch.from_numpy(x), tmp, f"taps{cin}")
            import onnx
            node = onnx.load(path).graph.node[0].name
            q = os.path.join(tmp, f"taps{cin}.fvq")
            ok(fovea("calibrate", path, "--frames", npy_frames(tmp, [x]), "--method", "minmax", "-o", q))
            ref, _ = run_inputs(path, {"x": x}, "fp32")
            run_inputs(path, {"x": x}, "fp16")
            np.save(os.path.join(tmp, "x.npy"), x)
            r = fovea("run", path, "--precision", "int8", "--qparams", q, "--input", f"x={tmp}/x.npy", "--out", tmp + "/o")
            if fits:
                ok(r)
                # the int8 roundings as independent uniform errors: each input by
                # up to s_x / 2, each weight by s_w / 2; the bound is 6 standard
                # deviations of their sum plus one output step s_y
                _, ranges, _ = parse_fvq(q)
                s_x, s_y = qparams(*ranges["x"])[0], qparams(*ranges["y"])[0]
                w = conv.weight.detach().numpy().reshape(2, -1).astype(np.float64)
                s_w = np.abs(w).max(axis=1) / 127
                xs = x.reshape(-1).astype(np.float64)
                sigma = np.sqrt((w ** 2).sum(1) * float(s_x) ** 2 / 12 + (xs ** 2).sum() * s_w ** 2 / 12)
                bound = 6 * sigma + float(s_y)
                err = np.abs(np.load(tmp + "/o/y.npy") - ref["y"]).reshape(2)
                print(f"  {cin}x{k}x{k} taps: int8 error {err} (bound {bound})")
                assert np.all(err <= bound), (err, bound)
            else:
                assert_clean_failure(r, node)
                assert "taps" in r.stderr and "32768" in r.stderr, r.stderr


def mixed_rounds(stdout):
    rounds = []
    for l in stdout.splitlines():
        if l.startswith("mixed: round"):
            rounds.append(dict(psnr=float(l.split("output PSNR ")[1].split(" dB")[0]),
                               cost=float(l.split("cost ")[1].split(" of")[0]),
                               all16=float(l.split("all-fp16: ")[1].rstrip(")")), line=l))
    return rounds


def calib_frames():
    calibrated("rdae8")
    return [f for seq in ["seq_09001", "seq_09002"] for f in denoise_crops(seq)]


@test
def mixed_precision_meets_its_budget():
    """calibrate --budget-psnr 2 dB above plain int8 (on the calibration
    frames) records a mixed choice; its last round meets the budget at a cost
    between all-int8 (1.0) and all-fp16, as calibrate prints them; `run
    --precision mixed` on those frames meets the budget measured here; a
    non-mixed file is refused for --precision mixed."""
    pattern = os.path.join(TMP, "denoise_calib", "seq_*", "*.exr")
    frames = calib_frames()
    q0, qm = os.path.join(TMP, "budget0.fvq"), os.path.join(TMP, "mixed.fvq")
    p8 = mixed_rounds(ok(fovea("calibrate", zoo("rdae8"), "--frames", pattern, "--budget-psnr", "0", "-o", q0)).stdout)[0]["psnr"]
    budget = p8 + 2.0
    rounds = mixed_rounds(ok(fovea("calibrate", zoo("rdae8"), "--frames", pattern, "--budget-psnr", f"{budget:.2f}",
                                   "-o", qm)).stdout)
    print("  " + "\n  ".join(r["line"] for r in rounds))
    last = rounds[-1]
    assert last["psnr"] >= budget - 0.005 and 1.0 <= last["cost"] <= last["all16"], last["line"]
    text = open(qm).read()
    assert "precision mixed" in text and " f16\n" in text and " s8\n" in text
    # the two sequences are two directories: state resets between them, as calibrate does
    outs = {p: [o["color_out"] for seq in (frames[:8], frames[8:])
                for o in run_sequence(zoo("rdae8"), seq, p, qm if p == "mixed" else None)[0]] for p in ["fp32", "mixed"]}
    measured = psnr(np.concatenate(outs["mixed"]), np.concatenate(outs["fp32"]))
    print(f"  run --precision mixed on the calibration frames: {measured:.2f} dB (budget {budget:.2f})")
    assert measured >= budget - 0.01, (measured, budget)
    # one sequence: two would be refused first, for outputs that collide (frame names repeat)
    one_seq = os.path.join(TMP, "denoise_calib", "seq_09001", "*.exr")
    r = fovea("run", zoo("rdae8"), "--precision", "mixed", "--qparams", calibrated("rdae8"), "--frames", one_seq,
              "--out", os.path.join(TMP, "mixed_bad"))
    assert_clean_failure(r, calibrated("rdae8"))


@test
def mixed_precision_reaches_what_all_fp16_reaches():
    """A budget 3 dB below what all-fp16 gives on the calibration frames
    (fovea debug's figure) is met: promoting every layer to fp16 is one
    solution, so the search must not stop short of it."""
    pattern = os.path.join(TMP, "denoise_calib", "seq_*", "*.exr")
    r = ok(fovea("debug", zoo("rdae8"), "--qparams", calibrated("rdae8"), "--frames", pattern))
    line = [l for l in r.stdout.splitlines() if l.startswith("output PSNR")][0]
    p16 = float(line.split("fp16 ")[1].split(" dB")[0])
    budget = min(p16 - 3.0, 80.0)
    r = fovea("calibrate", zoo("rdae8"), "--frames", pattern, "--budget-psnr", f"{budget:.2f}", "-o",
              os.path.join(TMP, "mixed_high.fvq"))
    rounds = mixed_rounds(r.stdout)
    print(f"  all-fp16 {p16:.2f} dB; budget {budget:.2f}; best round: "
          f"{max(rounds, key=lambda x: x['psnr'])['line'] if rounds else 'none'}")
    assert r.returncode == 0, f"{r.stderr.strip()} (all-fp16 gives {p16:.2f} dB)"


@test
def fp16_saturation_is_reported_by_run():
    """fovea run prints how many values saturated at 65504 (cmd_run.c does
    for EXR frames); the same for --input and for .npy frame directories."""
    x = np.linspace(0, 100, 64, dtype=f32).reshape(1, 1, 8, 8)
    with tempfile.TemporaryDirectory() as tmp:
        conv = nn.Conv2d(1, 1, 1)
        with torch.no_grad():
            conv.weight.fill_(1000.0)
            conv.bias.fill_(0.0)
        path = export_tiny(nn.Sequential(conv, nn.Conv2d(1, 1, 1)), torch.from_numpy(x), tmp, "sat")
        _, out = run_inputs(path, {"x": x}, "fp16")
        _, out2 = run_sequence(path, [{"x": x}], "fp16")
        assert "saturated" in out and "saturated" in out2, (out, out2)


@test
def exr_outputs_round_trip_exactly():
    """`fovea run --frames` EXR outputs hold the float32 values computed.  A
    ReLU model bound to color.R/G/B on 32x32 crops of the fixtures (scaled
    by 0.5-2, written here with OpenImageIO): every output pixel must equal
    relu(input) bit for bit.  (OpenEXRCore 3.1's ZIP encoder mixes up chunks
    whose deflate output is exactly as long as the input,
    AcademySoftwareFoundation/openexr#2306; these 300 frames contain one.)"""
    import onnx

    class Relu(nn.Module):
        def forward(self, color):
            return torch.relu(color)
    src = [read_exr(f)[0] for f in sorted(glob.glob(os.path.join(DENOISE, "seq_*", "*.exr")))]
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "relu.onnx")
        torch.onnx.export(Relu(), (torch.rand(1, 3, SIZE, SIZE),), path, input_names=["color"], output_names=["color_out"],
                          opset_version=13, dynamic_axes={"color": {2: "height", 3: "width"}, "color_out": {2: "height", 3: "width"}})
        m = onnx.load(path)
        for k in ["fovea.bind.color", "fovea.bind.color_out"]:
            e = m.metadata_props.add()
            e.key, e.value = k, "color.R,color.G,color.B"
        onnx.save(m, path)
        rng = np.random.default_rng(1)
        ins = []
        os.makedirs(os.path.join(tmp, "in"))
        for i in range(300):
            s = src[i % len(src)]
            y0, x0 = rng.integers(0, 128 - SIZE, 2)
            ch = {c: s[c][y0:y0 + SIZE, x0:x0 + SIZE] * f32(rng.uniform(0.5, 2)) for c in ["color.R", "color.G", "color.B"]}
            write_exr(os.path.join(tmp, "in", f"f_{i:04d}.exr"), ch)
            ins.append(ch)
        ok(fovea("run", path, "--precision", "fp32", "--frames", os.path.join(tmp, "in", "*.exr"), "--out", os.path.join(tmp, "out")))
        bad = []
        for i, ch in enumerate(ins):
            got, _ = read_exr(os.path.join(tmp, "out", f"f_{i:04d}.exr"))
            n = sum(int(np.sum(got[c].view(np.uint32) != np.maximum(v, 0).view(np.uint32))) for c, v in ch.items())
            if n:
                bad.append(f"f_{i:04d}.exr: {n} of {3 * SIZE * SIZE} values differ")
        assert not bad, "\n".join(bad)


# --- a long recurrent run -----------------------------------------------------------------

LONG_FRAMES = 300 if SANITIZE else 2000


@test
def long_recurrent_int8_run_stays_bounded():
    """2000 frames (300 under the sanitizers) through rdae8 at 32x32, int8
    and float: 32x32 crops of the 24 fixture frames at a slowly drifting
    offset, each frame's colour scaled by 0.5-2 with a little noise added,
    so the state never sees the same input twice (as .npy frame directories).
    No NaN or Inf anywhere; the int8 error against float on the last 100
    frames is at most twice (+1e-6) that on the first 100 (mean squared
    tone-mapped error): the recurrent state does not accumulate quantization
    error.  Measured on the host: about 7 ms (float) and 10 ms (int8) of
    CPU per frame, about 45 s of CPU for the test."""
    src = [denoise_tensors(read_exr(f)[0], 0, 0, 128) for f in sorted(glob.glob(os.path.join(DENOISE, "seq_*", "*.exr")))]
    rng = np.random.default_rng(2000)
    frames = []
    for i in range(LONG_FRAMES):
        s = src[(i // 8) % len(src)]
        y0, x0 = int(48 + 40 * np.sin(i / 97)), int(48 + 40 * np.cos(i / 131))
        t = {k: v[:, :, y0:y0 + SIZE, x0:x0 + SIZE].copy() for k, v in s.items()}
        t["color"] = np.maximum(t["color"] * f32(rng.uniform(0.5, 2.0)) + rng.normal(0, 0.01, t["color"].shape).astype(f32), 0)
        frames.append(t)
    outs = {}
    for p in ["fp32", "int8"]:
        o, stdout = run_sequence(zoo("rdae8"), frames, p, calibrated("rdae8") if p == "int8" else None, tag="long")
        print(f"  {p}: {LONG_FRAMES} frames")
        outs[p] = [f["color_out"] for f in o]
        for f in o:
            for k, v in f.items():
                assert np.all(np.isfinite(v)), f"{p}: {k} not finite"
    mse = [float(np.mean((tonemap(a) - tonemap(b)) ** 2)) for a, b in zip(outs["int8"], outs["fp32"])]
    first, last = float(np.mean(mse[:100])), float(np.mean(mse[-100:]))
    print(f"  int8 vs float: first 100 frames {-10 * np.log10(first):.2f} dB, last 100 {-10 * np.log10(last):.2f} dB")
    assert last <= 2 * first + 1e-6, (first, last)


@test
def softmax_over_channels_runs_in_every_precision():
    """Softmax over the channels (issue 14's per-pixel filter weights), added
    through docs/adding-an-operator.md: fp32, fp16 and int8 (where it stays in
    float between conversions) against torch, each pixel's weights summing to
    one.  Its generated code is test_codegen's softmax_generated_equals_the_interpreter."""
    torch.manual_seed(5)
    net = nn.Sequential(nn.Conv2d(3, 9, 3, padding=1), nn.Softmax(dim=1)).eval()
    x = torch.randn(1, 3, 8, 10)
    with torch.no_grad():
        want = net(x).numpy()
    d = tempfile.mkdtemp(dir=TMP, prefix="softmax")
    path = os.path.join(d, "softmax.onnx")
    torch.onnx.export(net, (x,), path, input_names=["x"], output_names=["y"], opset_version=13)
    frames = [{"x": (torch.randn(1, 3, 8, 10) * 1.5).numpy()} for _ in range(3)] + [{"x": x.numpy()}]
    q = os.path.join(d, "softmax.fvq")
    ok(fovea("calibrate", path, "--frames", write_npy_frames(os.path.join(d, "calib"), frames), "-o", q))
    # fp32: float rounding only; fp16: binary16 inputs, weights and outputs (2^-11 relative);
    # int8: the logits within about one quantization step (about 0.03 here), which moves a weight by
    # less than half of it (measured: 3e-8, 1.2e-4, 4.1e-3)
    for precision, qp, bound in [("fp32", None, 1e-6), ("fp16", None, 1e-3), ("int8", q, 0.02)]:
        outs, _ = run_inputs(path, {"x": x.numpy()}, precision, qp, tag="softmax_" + precision)
        got = outs["y"]
        assert got.shape == want.shape, (precision, got.shape)
        err = float(np.abs(got - want).max())
        assert err <= bound, (precision, err, bound)
        assert float(np.abs(got.sum(axis=1) - 1).max()) <= 2e-3, precision
    shutil.rmtree(d)


if __name__ == "__main__":
    try:
        if os.environ.get("FV_QUALITY_FLOORS_OUT"):
            import atexit
            atexit.register(lambda: write_floors(os.environ["FV_QUALITY_FLOORS_OUT"]))
        fvtest.main()
    finally:
        shutil.rmtree(TMP, ignore_errors=True)
