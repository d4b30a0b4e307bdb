"""PyTorch (Debian python3-torch 1.13) timings of the zoo models, fp32 and int8.

    /usr/bin/python3 bench/peers/torch_bench.py [--models rdae8,...] [--threads 1,2]
        [--reps 3] [--warmup 1] [--size 1280x720] [--prec fp32,int8] [--layout auto|nchw|nhwc]

fp32: load_zoo(name) in eval mode under torch.no_grad(), on the raw frame tensors
(frames.py: tiled fixture frames).  --layout auto times one frame in each memory
format (NCHW, channels_last) at half size with 2 threads and keeps the faster
(--layout-cache: remembered across the rounds of one bench/run.sh).

int8: FX graph mode post-training static quantization (torch.ao.quantization,
prepare_fx / convert_fx) with the 'x86' backend where this build has it, else
'fbgemm' (neither is compiled into Debian's torch: then 'onednn', then 'qnnpack'),
with that backend's default qconfig mapping (except F.conv2d, kept fp32: the
denoisers' fixed box filter, which FX 1.13 cannot convert without a bias);
calibrated on the 4 fixture frames of frames.calib_inputs.  Conv, LeakyReLU/ELU and the
tensors between them run quantized; log/exp/div stay fp32 with (de)quantize
around them, as the FX quantizer decides.  DeepFocus' SpaceToDepth/DepthToSpace
(autograd.Function in models.py, not FX-traceable) are traced as leaf functions.
Error of int8 vs fp32 on the benchmark frame: PSNR after (x/(1+x))^(1/2.2) and
relative L2.  A failure is reported as an X row with the exception text.

Output rows (bench/run.sh collects them; GMAC is filled in from the conv shapes):
  S,torch,<model>,torch,<fp32|int8>,<threads>,<variant>,<ms>,-
  E,torch,<model>,torch,int8,-,<psnr dB>,<rel L2>,fx-<backend>
  X,torch,<model>,torch,<prec>,-,<why>
"""
import argparse
import json
import os
import statistics
import sys
import time
import traceback

import torch
import torch.fx
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import frames  # noqa: E402
from frames import Z  # noqa: E402


def _s2d(x, r):
    return Z.space_to_depth(x, r)


def _d2s(x, r):
    return Z.depth_to_space(x, r)


torch.fx.wrap("_s2d")
torch.fx.wrap("_d2s")
# models.recip builds torch.tensor(1.0, dtype=x.dtype), which FX cannot trace (x.dtype
# is a Proxy); make it a leaf call.  fx.wrap registers the calling module's globals,
# so run it with models.py's globals, i.e. as if at the top level of models.py.
exec("torch.fx.wrap('recip')", Z.__dict__)


class _FxShuffle:
    """Stands in for models._S2D/_D2S (autograd.Functions, which FX cannot trace)
    while a DeepFocus-family module is traced: .apply looks up the wrapped leaf
    function at call time, so the trace records _s2d/_d2s calls."""

    def __init__(self, name):
        self.name = name

    def apply(self, x, r):
        return globals()[self.name](x, r)


class FxDeepFocus(torch.nn.Module):
    """The zoo module itself, its pixel shuffles traced as leaf calls (same
    weights, same arithmetic; checked against the original before use)."""

    def __init__(self, m):
        super().__init__()
        self.m = m

    def forward(self, color, depth, focus, aperture, focal_px):
        return self.m(color, depth, focus, aperture, focal_px)


class FxUNet(torch.nn.Module):
    """Fixed-arity wrappers (FX wants named inputs, not *states); color_out only."""

    def __init__(self, m):
        super().__init__()
        self.m = m

    def forward(self, color, albedo, normal, depth, roughness):
        return self.m(color, albedo, normal, depth, roughness)[0]


class FxRDAE(FxUNet):
    def forward(self, color, albedo, normal, depth, roughness, s0, s1, s2, s3, s4):
        return self.m(color, albedo, normal, depth, roughness, s0, s1, s2, s3, s4)[0]


def fx_wrapper(model, name):
    fam = frames.family(name)
    if fam == "deepfocus":
        return FxDeepFocus(model)
    if fam == "rdae" and model.num_states != 5:
        raise RuntimeError(f"FxRDAE wrapper expects 5 states, {name} has {model.num_states}")
    return FxRDAE(model) if fam == "rdae" else FxUNet(model)


def first(out):
    return out[0] if isinstance(out, (tuple, list)) else out


def emit(*f):
    print(",".join(str(x) for x in f), flush=True)


def timed(fn, reps, warmup):
    out = None
    for _ in range(warmup):
        out = fn()
    ms = []
    for _ in range(reps):
        t0 = time.perf_counter()
        out = fn()
        ms.append((time.perf_counter() - t0) * 1e3)
    return ms, out


def to_layout(ins, layout):
    if layout != "nhwc":
        return ins
    return [x.contiguous(memory_format=torch.channels_last) if x.dim() == 4 and x.shape[2] > 1 else x
            for x in ins]


def pick_layout(model, name, w, h):
    """Faster of NCHW / channels_last on a half-size frame, 2 threads: one warm-up
    each, then two alternating timed runs each, best of two."""
    torch.set_num_threads(2)
    hh, ww = (h // 2) // 16 * 16, (w // 2) // 16 * 16
    ins = [torch.from_numpy(x) for x in frames.bench_inputs(name, hh, ww, model=model)]
    fmt = {"nchw": torch.contiguous_format, "nhwc": torch.channels_last}
    best = {}
    with torch.no_grad():
        for rnd in range(3):
            for layout in ("nchw", "nhwc"):
                m = model.to(memory_format=fmt[layout])
                x = to_layout(ins, layout)
                ms, _ = timed(lambda: m(*x), 1, 0)
                if rnd:
                    best[layout] = min(best.get(layout, 1e30), ms[0])
    model.to(memory_format=torch.contiguous_format)
    pick = min(best, key=best.get)
    sys.stderr.write(f"torch: {name} layout probe at {ww}x{hh}: nchw {best['nchw']:.1f} ms, "
                     f"channels_last {best['nhwc']:.1f} ms -> {pick}\n")
    return pick


def cached_layout(path, model, name, w, h):
    """pick_layout, remembered in `path` so that every round of a run uses the same."""
    cache, key = {}, f"{name}@{w}x{h}"
    if path and os.path.exists(path):
        with open(path) as f:
            cache = json.load(f)
    if key not in cache:
        cache[key] = pick_layout(model, name, w, h)
        if path:
            with open(path, "w") as f:
                json.dump(cache, f)
    return cache[key]


def quantize(model, name, backend):
    from torch.ao.quantization import get_default_qconfig_mapping
    from torch.ao.quantization.quantize_fx import convert_fx, prepare_fx
    torch.backends.quantized.engine = backend
    wrapped = fx_wrapper(model, name)
    calib = [[torch.from_numpy(x) for x in c] for c in frames.calib_inputs(name, model=model)]
    with torch.no_grad():   # the FX wrapper must compute what the module computes
        a, b = first(model(*calib[0])), wrapped(*calib[0])
        if not torch.allclose(a, b, rtol=1e-5, atol=1e-6):
            raise RuntimeError("FX wrapper differs from the zoo module")
    # F.conv2d without bias (the denoisers' fixed box filter on a buffer) breaks
    # convert_fx in 1.13 ("conv2d_prepack() is missing value for argument 'bias'"):
    # keep functional convs fp32; every nn.Conv2d is quantized.
    qmap = get_default_qconfig_mapping(backend).set_object_type(F.conv2d, None)
    saved = Z._S2D, Z._D2S
    Z._S2D, Z._D2S = _FxShuffle("_s2d"), _FxShuffle("_d2s")
    try:
        prepared = prepare_fx(wrapped, qmap, tuple(calib[0]))
    finally:
        Z._S2D, Z._D2S = saved
    with torch.no_grad():
        for c in calib:
            prepared(*c)
    return convert_fx(prepared)


def clean(e):
    return f"{type(e).__name__}: {e}".replace(",", ";").replace("\n", " ")[:300]


BACKENDS = ["x86", "fbgemm", "onednn", "qnnpack"]   # in order of preference


def run_int8(model, name, ins, ref, threads, args, engines):
    """First backend that quantizes and runs the model; X rows for those that fail."""
    for backend in BACKENDS:
        if backend not in engines:
            continue
        try:
            torch.set_num_threads(2)
            q = quantize(model, name, backend)
        except Exception as e:
            emit("X", "torch", name, "torch", "int8", "-", f"FX {backend} quantization failed: {clean(e)}")
            traceback.print_exc()
            continue
        out, rows = None, []
        with torch.no_grad():
            try:
                for t in threads:
                    torch.set_num_threads(t)
                    ms, out = timed(lambda: q(*ins), args.reps, args.warmup)
                    rows.append((t, ms))
            except Exception as e:
                emit("X", "torch", name, "torch", "int8", "-", f"FX {backend} model failed to run: {clean(e)}")
                traceback.print_exc()
                continue
        for t, ms in rows:
            for v in ms:
                emit("S", "torch", name, "torch", "int8", t, f"fx-{backend}", f"{v:.3f}", "-")
            sys.stderr.write(f"torch: {name} int8 fx-{backend} {t} thr: median {statistics.median(ms):.1f} ms\n")
        if ref is not None:
            psnr, rel = frames.error_vs(first(out).numpy(), ref)
            emit("E", "torch", name, "torch", "int8", "-", f"{psnr:.2f}", f"{rel:.4g}", f"fx-{backend}")
        return


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--models", default="rdae8,rdae16,rdae32,unet16,deepfocus")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--size", default="1280x720")
    ap.add_argument("--prec", default="fp32,int8")
    ap.add_argument("--layout", default="auto", choices=["auto", "nchw", "nhwc"])
    ap.add_argument("--layout-cache", help="JSON file: auto's choice per model and size, reused if present")
    ap.add_argument("--models-dir", default=Z.MODELS_DIR, help="where <name>.pt are (bench/run.sh: a snapshot)")
    args = ap.parse_args()
    w, h = (int(v) for v in args.size.split("x"))
    threads = [int(t) for t in args.threads.split(",")]
    precs = args.prec.split(",")
    engines = list(torch.backends.quantized.supported_engines)
    sys.stderr.write(f"torch {torch.__version__}, quantized engines {engines}\n")
    if "int8" in precs:
        for b in ("x86", "fbgemm"):
            if b not in engines:
                emit("X", "torch", "-", "torch", "int8", "-",
                     f"backend {b} not available: torch.backends.quantized.supported_engines = "
                     f"{' '.join(engines)} (Debian's python3-torch is built without FBGEMM)")
    for name in args.models.split(","):
        model = Z.load_zoo(name, path=os.path.join(args.models_dir, name + ".pt"))
        ins = [torch.from_numpy(x) for x in frames.bench_inputs(name, h, w, model=model)]
        ref = None
        if "fp32" in precs:
            layout = args.layout if args.layout != "auto" else cached_layout(args.layout_cache, model, name, w, h)
            m = model.to(memory_format=torch.channels_last if layout == "nhwc" else torch.contiguous_format)
            x = to_layout(ins, layout)
            with torch.no_grad():
                for t in threads:
                    torch.set_num_threads(t)
                    ms, out = timed(lambda: m(*x), args.reps, args.warmup)
                    for v in ms:
                        emit("S", "torch", name, "torch", "fp32", t, layout, f"{v:.3f}", "-")
                    sys.stderr.write(f"torch: {name} fp32 {layout} {t} thr: median {statistics.median(ms):.1f} ms\n")
                    ref = first(out).contiguous().numpy()
            model.to(memory_format=torch.contiguous_format)
        if "int8" in precs:
            run_int8(model, name, ins, ref, threads, args, engines)
    return 0


if __name__ == "__main__":
    sys.exit(main())
