"""Benchmark and calibration inputs for the zoo models (shared by torch_bench.py and
ort_prep.py, so every runtime sees the same frames).

Realistic rather than uniform noise: the committed 128x128 denoising fixtures
(tests/data/denoise, Blender 1 spp renders with their passes) are tiled to the
benchmark size.  The recurrent state of the rdae models is what the fp32 torch
model itself produced for the previous fixture frames at 128x128, tiled the same
way (state level K tiles with period 128 / 2^K, so it lines up with the frame).
DeepFocus gets the fixture's clean reference as its all-in-focus color, its depth,
focus at the frame's median depth and an 8 mm aperture radius.

    bench_inputs(name, h, w)  -> list of float32 arrays in ONNX input order
    calib_inputs(name)        -> a few such lists at 128x128 (calibration frames)
    input_names(name)         -> the ONNX input names
"""
import os
import sys

import numpy as np
import torch

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "host_tools", "zoo"))
import data as D        # noqa: E402
import models as Z      # noqa: E402

FIXTURES = os.path.join(ROOT, "tests", "data", "denoise")
BENCH_SEQ, BENCH_FRAME = "seq_09001", 3
# calibration: other frames of the benchmark scene plus the first frames of the other
# two fixture scenes (the benchmark frame itself is not among them); with other scenes
# only, the output range of the untrained models was clipped (DeepFocus: 0.8 vs 3.2).
CALIB_FRAMES = [("seq_09001", 1), ("seq_09001", 2), ("seq_09002", 1), ("seq_09003", 1)]
APERTURE = 0.008

_seq_cache = {}


def _seq(name):
    if name not in _seq_cache:
        _seq_cache[name] = D.load_sequence(os.path.join(FIXTURES, name), use_cache=False)
    return _seq_cache[name]


def family(name):
    return Z.ZOO[name][0]


def input_names(name):
    if family(name) == "deepfocus":
        return ["color", "depth", "focus", "aperture", "focal_px"]
    names = ["color", "albedo", "normal", "depth", "roughness"]
    if family(name) in ("rdae", "kpcn"):  # recurrent denoisers
        names += [f"state_in.{k}" for k in range(Z.ZOO[name][1]["levels"] + 1)]
    return names


def _tile(a, h, w):
    """a [1,C,ha,wa] -> [1,C,h,w] by periodic repetition (cropped)."""
    ry, rx = -(-h // a.shape[2]), -(-w // a.shape[3])
    return np.ascontiguousarray(np.tile(a, (1, 1, ry, rx))[:, :, :h, :w])


def _frame(seq, t):
    return [seq[k][t:t + 1] for k in ("color", "albedo", "normal", "depth", "roughness")]


def _states_before(model, seq, t):
    """State of the recurrent model entering frame t, running frames 0..t-1 at fixture size."""
    _, _, h, w = seq["color"].shape
    states = model.zero_states(1, h, w)
    with torch.no_grad():
        for i in range(t):
            out = model(*[torch.from_numpy(x) for x in _frame(seq, i)], *states)
            states = list(out[1:])
    return [s.numpy() for s in states]


def _inputs_at(name, model, seq, t, h, w):
    if family(name) == "deepfocus":
        color = seq["reference"][t:t + 1]
        depth = seq["depth"][t:t + 1]
        focus = np.full((1, 1, 1, 1), float(np.median(depth)), np.float32)
        aperture = np.full((1, 1, 1, 1), APERTURE, np.float32)
        focal_px = np.full((1, 1, 1, 1), Z.ZOO_FOCAL_PX, np.float32)  # the fixture's camera and pixel scale
        return [_tile(color, h, w), _tile(depth, h, w), focus, aperture, focal_px]
    ins = [_tile(x, h, w) for x in _frame(seq, t)]
    if family(name) in ("rdae", "kpcn"):  # recurrent denoisers
        for k, s in enumerate(_states_before(model, seq, t)):
            ins.append(_tile(s, h >> k, w >> k))
    return [np.ascontiguousarray(x, dtype=np.float32) for x in ins]


def bench_inputs(name, h=720, w=1280, model=None):
    model = model or Z.load_zoo(name)
    return _inputs_at(name, model, _seq(BENCH_SEQ), BENCH_FRAME, h, w)


def calib_inputs(name, model=None):
    """The CALIB_FRAMES at fixture size (128x128), each with the recurrent state it
    would really have (from the frames before it in its sequence)."""
    model = model or Z.load_zoo(name)
    out = []
    for seq_name, t in CALIB_FRAMES:
        seq = _seq(seq_name)
        _, _, h, w = seq["color"].shape
        out.append(_inputs_at(name, model, seq, t, h, w))
    return out


def tonemap(x):
    x = np.maximum(np.asarray(x, np.float64), 0)
    return (x / (1 + x)) ** (1 / 2.2)


def error_vs(out, ref):
    """(PSNR in dB on tonemapped values, peak 1; relative L2 ||out-ref|| / ||ref||)."""
    mse = float(np.mean((tonemap(out) - tonemap(ref)) ** 2))
    psnr = float("inf") if mse == 0 else 10 * np.log10(1.0 / mse)
    ref64 = np.asarray(ref, np.float64)
    rel = float(np.linalg.norm(np.asarray(out, np.float64) - ref64) / max(np.linalg.norm(ref64), 1e-30))
    return psnr, rel
