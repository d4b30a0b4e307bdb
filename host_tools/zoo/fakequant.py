"""Fovea's int8 arithmetic in PyTorch, for quantization-aware fine-tuning.

    fq = FakeQuant(module, "models/rdae8.onnx", "rdae8.fvq")
    outs = fq.run_exact(inputs)            # what `fovea run --precision int8 --qparams` computes
    outs = fq.forward(inputs, states)      # the same values, with straight-through gradients

The graph is the ONNX export of the zoo module (its initializers are the
module's parameters and buffers, by state_dict name), prepared as Fovea
prepares it (codegen/passes.c: Conv + Relu/LeakyRelu/Clip fused; codegen/
lower_s8.c: input and output stages in float, every other node int8 where
docs/numerics.md gives it an integer rule), with the ranges of the .fvq file
that `fovea calibrate` wrote for that ONNX file.

Exact mode (run_exact, and the values of forward) reproduces docs/numerics.md:
quantization with float32 division, round half away from zero and the clamps;
weights per output channel and int32 biases as lower_s8.c makes them; the
int32 accumulator (held in float64, where integer sums below 2^53 are exact);
requantization (acc * m + 2^(n-1)) >> n in int64 with the int32 wrap of
fv_requantize; Add/Sub with one shift, Mul, Concat, max pooling, nearest
Resize, pixel shuffles and the 256-entry tables of the unary operators.  The
float nodes (the input and output stages, and core nodes without an integer
rule: Max, Min, a Div by a tensor) run in float32, their transcendental
functions through the C library's logf/expf/expm1f (ctypes), as the
reference interpreter calls them.  tests/py/test_fakequant.py checks the
outputs against `fovea run` bit for bit.

forward() is the training mode: every tensor carries the exact value and a
float path for the gradient (the same operator in float on the dequantized
inputs, the weights fake-quantized); the value is the exact one, the gradient
the float path's (straight-through), zeroed where a quantized tensor clamps
at its range.  The ranges stay those of the .fvq: `finetune --export` writes
them beside the fine-tuned ONNX file (tied to its hash), so that `fovea run`
computes what training computed; `fovea calibrate` on the new file picks new
ranges instead.

    /usr/bin/python3 host_tools/zoo/fakequant.py finetune rdae8 --qparams Q.fvq \\
        --steps 200 --out rdae8_qat.pt [--data data/train] [--ckpt C.pt] [--export rdae8_qat.onnx]
"""
import argparse
import ctypes
import math
import os
import sys

import numpy as np
import onnx
import torch
import torch.nn.functional as F
from onnx import numpy_helper

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import models as Z  # noqa: E402

INPUT_LIMIT = 1024.0          # FV_INPUT_LIMIT: graph inputs are clamped here
BIAS_LIMIT = float(1 << 30)   # int32 biases are clamped to +-2^30
CORE_OPS = {"Conv", "BatchNormalization", "MaxPool", "AveragePool", "Resize", "Upsample"}
FUSABLE = {"Relu", "LeakyRelu", "Clip"}
UNARY = {"Relu", "LeakyRelu", "Elu", "Tanh", "Sigmoid", "Clip", "Log", "Exp", "Abs", "Sqrt", "Neg", "Floor"}
BINARY = {"Add", "Sub", "Mul", "Div", "Max", "Min"}
PASS = {"MaxPool", "SpaceToDepth", "DepthToSpace", "Identity"}
# what the zoo's models use; anything else (Pow, AveragePool, Softmax, BatchNormalization, Slice,
# Pad, layout no-ops) is refused rather than run with numerics Fovea does not have
SUPPORTED = UNARY | BINARY | PASS | {"Conv", "Concat", "Resize", "Upsample"}

# --- the C library's float functions (the reference interpreter's) --------------------

_libm = ctypes.CDLL("libm.so.6")
for _f in ("logf", "expf", "expm1f", "tanhf", "sqrtf", "floorf"):
    getattr(_libm, _f).restype = ctypes.c_float
    getattr(_libm, _f).argtypes = [ctypes.c_float]


def libm(name, x):
    """float32 tensor -> f(x) by the C library, element by element."""
    fn = getattr(_libm, name)
    a = x.detach().cpu().numpy().astype(np.float32).ravel()
    out = np.fromiter((fn(v) for v in a.tolist()), np.float32, a.size)
    return torch.from_numpy(out.reshape(x.shape))


def f32(v):
    """A Python float rounded to float32, as a Python float."""
    return float(np.float32(v))


def round_away(x):
    """C round/lround on a double: half away from zero (x - trunc(x) is exact)."""
    t = math.trunc(x)
    if abs(x - t) >= 0.5:
        t += 1 if x > 0 else -1
    return t


def round_away_t(r):
    t = torch.trunc(r)
    return torch.where((r - t).abs() >= 0.5, t + torch.sign(r), t)


def qparams_from_range(lo, hi):
    """fv_qparams_from_range: (scale as float32, zero point)."""
    lo, hi = f32(lo), f32(hi)
    lo, hi = min(lo, 0.0), max(hi, 0.0)
    if not (hi - lo > 1e-30) or not math.isfinite(hi - lo):
        return f32(1.0 / 256.0), 0
    s = (hi - lo) / 255.0
    zp = round_away(-128.0 - lo / s)
    return f32(s), int(min(max(zp, -128), 127))


def requant_from_double(mult):
    """fv_requant_from_double: (m, n) with m in [2^30, 2^31), M ~= m 2^-n."""
    if not mult >= 0 or not math.isfinite(mult) or mult >= 1073741824.0:
        raise ValueError(f"requantization multiplier {mult} out of range")
    if mult == 0:
        return 0, 31
    f, e = math.frexp(mult)
    m, n = round_away(f * 2147483648.0), 31 - e
    if m == 1 << 31:
        m, n = m >> 1, n - 1
    if n > 62:
        m, n = round_away(math.ldexp(mult, 62)), 62
    if n < 1:
        raise ValueError(f"requantization multiplier {mult} out of range")
    return int(m), int(n)


def quantize(x, scale, zp):
    """fv_quantize_s8_ref: float32 division, NaN -> 0, round half away, clamp."""
    x = x.to(torch.float32)
    r = torch.where(torch.isnan(x), torch.zeros_like(x), x / torch.tensor(scale, dtype=torch.float32))
    r = torch.clamp(r, -512.0, 512.0)
    return torch.clamp(round_away_t(r).to(torch.int64) + zp, -128, 127)


def dequantize(q, scale, zp):
    return torch.tensor(scale, dtype=torch.float32) * (q - zp).to(torch.float32)


def rshift_round(p, n):
    """(p + 2^(n-1)) >> n on int64 (arithmetic shift = floor division)."""
    return torch.div(p + (torch.ones_like(n) << (n - 1)), torch.ones_like(n) << n, rounding_mode="floor")


def wrap_int32(v):
    return torch.remainder(v + (1 << 31), 1 << 32) - (1 << 31)


def requant_clamp(acc, m, n, zp, lo=-128, hi=127):
    """fv_requantize_clamp_s8: the value kept in 64 bits."""
    m = torch.as_tensor(m, dtype=torch.int64)
    n = torch.as_tensor(n, dtype=torch.int64)
    return torch.clamp(zp + rshift_round(acc * m, n), lo, hi)


# --- the graph, prepared as Fovea prepares it ------------------------------------------

class Node:
    def __init__(self, op, name, inputs, outputs, attrs):
        self.op, self.name, self.inputs, self.outputs, self.attrs = op, name, inputs, outputs, attrs
        self.act = None            # a fused activation: (op, alpha, beta)
        self.precision = "f32"
        self.low = {}              # the int8 lowering (lower_s8.c)


def _act_of(op, attrs):
    if op == "LeakyRelu":
        return ("LeakyRelu", f32(attrs.get("alpha", 0.01)), 0.0)
    if op == "Clip":
        return ("Clip", attrs["min"], attrs["max"])
    if op == "Elu":
        return ("Elu", f32(attrs.get("alpha", 1.0)), 0.0)
    return (op, 0.0, 0.0)


class Graph:
    """The ONNX file as Fovea's prepared graph, with the .fvq ranges."""

    def __init__(self, onnx_path, fvq_path=None):
        m = onnx.load(onnx_path)
        g = m.graph
        meta = {p.key: p.value for p in m.metadata_props}
        self.consts = {t.name: torch.from_numpy(numpy_helper.to_array(t).copy()) for t in g.initializer}
        inits = set(self.consts)
        self.inputs = [i.name for i in g.input if i.name not in inits]
        self.outputs = [o.name for o in g.output]
        self.states = [tuple(s.split(":")) for s in meta.get("fovea.state", "").split(",") if s]
        self.nodes = []
        for n in g.node:
            attrs = {a.name: onnx.helper.get_attribute_value(a) for a in n.attribute}
            if n.op_type == "Constant":
                self.consts[n.output[0]] = torch.from_numpy(numpy_helper.to_array(attrs["value"]).copy())
                continue
            node = Node(n.op_type, n.name, list(n.input), list(n.output[:1]), attrs)
            if n.op_type == "Clip":     # bounds as inputs (opset 11+) become attributes, as infer_clip
                lo = attrs.get("min", -math.inf)
                hi = attrs.get("max", math.inf)
                if len(n.input) > 1 and n.input[1]:
                    lo = float(self.consts[n.input[1]])
                if len(n.input) > 2 and n.input[2]:
                    hi = float(self.consts[n.input[2]])
                node.attrs["min"], node.attrs["max"] = f32(lo), f32(hi)
                node.inputs = n.input[:1]
            if n.op_type == "Resize":
                node.inputs = n.input[:1]
                node.attrs["scales"] = self.consts[n.input[2]].tolist() if len(n.input) > 2 and n.input[2] else None
                node.attrs["sizes"] = self.consts[n.input[3]].tolist() if len(n.input) > 3 and n.input[3] else None
            if n.op_type == "Conv" and (attrs.get("group", 1) != 1 or attrs.get("auto_pad", b"NOTSET") not in (b"NOTSET", "NOTSET")):
                raise NotImplementedError(f"{onnx_path}: node \"{n.name}\": grouped or auto-padded Conv")
            if n.op_type not in SUPPORTED:
                raise NotImplementedError(f"{onnx_path}: node \"{n.name}\" ({n.op_type}): not emulated by fakequant.py")
            self.nodes.append(node)
        self._fuse()
        self._stages()
        self.ranges = read_fvq(fvq_path, onnx_path) if fvq_path else {}
        if fvq_path:
            self._lower()

    def consumers(self, t):
        return [n for n in self.nodes if t in n.inputs]

    def _fuse(self):
        keep = []
        fused = set()
        for n in self.nodes:
            if id(n) in fused:
                continue
            if n.op == "Conv" and n.outputs[0] not in self.outputs:
                cs = self.consumers(n.outputs[0])
                if len(cs) == 1 and cs[0].op in FUSABLE and len(cs[0].inputs) == 1 \
                        and sum(i == n.outputs[0] for i in cs[0].inputs) == 1:
                    n.act = _act_of(cs[0].op, cs[0].attrs)
                    n.outputs = cs[0].outputs
                    fused.add(id(cs[0]))
            keep.append(n)
        self.nodes = keep

    def is_const(self, t):
        return t in self.consts

    def _stages(self):
        state_in = {a for a, _ in self.states}
        state_out = {b for _, b in self.states}
        float_in = set(self.consts) | {i for i in self.inputs if i not in state_in}
        stage = {}
        for n in self.nodes:
            stage[id(n)] = 0
            if n.op in CORE_OPS:
                continue
            if all(not i or i in float_in for i in n.inputs):
                stage[id(n)] = 1
                float_in.add(n.outputs[0])
        for k in range(len(self.nodes) - 1, -1, -1):
            n = self.nodes[k]
            t = n.outputs[0]
            if stage[id(n)] or n.op in CORE_OPS or t in state_out:
                continue
            ok, used = True, t in self.outputs
            for c in self.nodes[k + 1:]:
                if t in c.inputs:
                    used = True
                    ok = ok and stage[id(c)] == 2
            if ok and used:
                stage[id(n)] = 2
        self.storage = {}
        for n in self.nodes:
            n.precision = "s8" if stage[id(n)] == 0 and self._has_s8_rule(n) else "f32"
            self.storage[n.outputs[0]] = n.precision
        for i in self.inputs:
            self.storage[i] = "f32"
        for a, b in self.states:
            self.storage[a] = self.storage[b]

    def _has_s8_rule(self, n):
        if n.op in ("Max", "Min"):
            return False
        if n.op == "Div":
            return self.is_const(n.inputs[1])
        if n.op in ("Resize", "Upsample"):
            return n.attrs.get("mode", b"nearest") in (b"nearest", "nearest")
        return True

    # --- lowering (lower_s8.c) ---
    def _set_q(self, t):
        if t not in self.ranges:
            raise ValueError(f"tensor \"{t}\" has no calibrated range (run fovea calibrate)")
        self.q[t] = qparams_from_range(*self.ranges[t])

    def _lower(self):
        self.q = {}
        for a, b in self.states:
            if b in self.ranges:
                self.ranges[a] = self.ranges[b]
            if self.storage[a] == "s8" and a in self.ranges:
                self.q[a] = qparams_from_range(*self.ranges[a])
        producers = {n.outputs[0] for n in self.nodes}
        for n in self.nodes:
            if n.precision != "s8":
                continue
            for t in n.inputs:
                if not t or self.is_const(t):
                    continue
                if self.storage[t] != "s8" or t not in producers:
                    self._set_q(t)
            y = n.outputs[0]
            if n.op in PASS or n.op in ("Resize", "Upsample"):
                self.q[y] = self.q[n.inputs[0]]
            else:
                self._set_q(y)
            if n.op in ("Add", "Sub", "Mul", "Div"):
                self._lower_binary(n)
            elif n.op == "Concat":
                so, zo = self.q[y]
                n.low["rq"] = [None if self.q[t] == (so, zo) else requant_from_double(self.q[t][0] / so)
                               for t in n.inputs]
            elif n.op in UNARY:
                n.low["lut"] = self._lut(n)

    def _lower_binary(self, n):
        so, zo = self.q[n.outputs[0]]
        ops = []
        for k, t in enumerate(n.inputs):
            if self.is_const(t):       # symmetric per tensor (quantize_const)
                v = self.consts[t].to(torch.float32)
                if n.op == "Div" and k == 1:
                    v = torch.tensor(1.0, dtype=torch.float32) / v
                mx = float(v.abs().max()) if v.numel() else 0.0
                s = f32(np.float32(mx) / np.float32(127.0)) if mx > 0 else 1.0
                q = round_away_t(v / torch.tensor(s, dtype=torch.float32)).to(torch.int64)
                n.low[f"const{k}"] = q
                ops.append((s, 0))
            else:
                ops.append(self.q[t])
        (sa, za), (sb, zb) = ops
        n.low["zp"] = (za, zb)
        if n.op in ("Mul", "Div"):
            n.low["rq"] = requant_from_double(sa * sb / so)
            return
        ka, kb = sa / so, sb / so
        _, e = math.frexp(max(ka, kb))
        sh = min(30 - e, 62)
        if sh < 1:
            raise ValueError(f"node {n.name}: input scales too far from the output's")
        n.low["k"] = (round_away(math.ldexp(ka, sh)), round_away(math.ldexp(kb, sh)) * (-1 if n.op == "Sub" else 1))
        n.low["n"] = sh

    def _lut(self, n):
        si, zi = self.q[n.inputs[0]]
        so, zo = self.q[n.outputs[0]]
        q = torch.arange(-128, 128, dtype=torch.int64)
        v = dequantize(q, si, zi)
        f = unary_exact(_act_of(n.op, n.attrs), v)
        out = quantize(f, so, zo)
        out = torch.where(torch.isnan(f), torch.full_like(out, zo), out)
        out = torch.where(torch.isinf(f), torch.where(f > 0, 127, -128), out)
        return out

    def out_bounds(self, n):
        """[lo, hi] of an int8 output: [-128, 127] narrowed by a fused ReLU or Clip."""
        so, zo = self.q[n.outputs[0]]
        act = n.act or ("Identity", 0.0, 0.0)
        if act[0] == "Relu":
            return max(zo, -128), 127
        if act[0] == "Clip":
            return (int(quantize(torch.tensor([act[1]]), so, zo)[0]), int(quantize(torch.tensor([act[2]]), so, zo)[0]))
        return -128, 127

    def conv_lowering(self, n, w, b):
        """Weights, bias and multipliers of an int8 Conv from float w, b (lower_s8.c)."""
        w = w.detach().to(torch.float32)
        oc = w.shape[0]
        mx = w.reshape(oc, -1).abs().max(1).values
        sw = torch.where(mx > 0, mx / torch.tensor(127.0, dtype=torch.float32), torch.ones_like(mx))
        wq = torch.clamp(round_away_t(w / sw.view(-1, 1, 1, 1)), -127, 127)
        si, _ = self.q[n.inputs[0]]
        so, zo = self.q[n.outputs[0]]
        acc_scale = [si * float(s) for s in sw.tolist()]
        bias = torch.zeros(oc, dtype=torch.float64)
        if b is not None:
            bl = b.detach().to(torch.float32).tolist()
            bias = torch.tensor([max(-BIAS_LIMIT, min(BIAS_LIMIT, float(round_away(bv / a)) if not math.isnan(bv / a) else 0.0))
                                 for bv, a in zip(bl, acc_scale)], dtype=torch.float64)
        act = n.act or ("Identity", 0.0, 0.0)
        pos = [requant_from_double(a / so) for a in acc_scale]
        neg = [requant_from_double(a / so * act[1]) for a in acc_scale] if act[0] == "LeakyRelu" else pos
        lo, hi = self.out_bounds(n)
        col = lambda v: torch.tensor(v, dtype=torch.int64).view(1, -1, 1, 1)
        return dict(wq=wq.to(torch.float64), sw=sw, bias=bias, mp=col([p[0] for p in pos]), np=col([p[1] for p in pos]),
                    mn=col([p[0] for p in neg]), nn=col([p[1] for p in neg]), lo=lo, hi=hi)


def read_fvq(path, onnx_path):
    """The ranges of a .fvq, which must be the one made for onnx_path (its SHA-256)."""
    import hashlib
    ranges = {}
    with open(path) as f:
        lines = f.read().split("\n")
    if not lines or lines[0].strip() != "fovea-qparams 1":
        raise ValueError(f"{path}: not a fovea-qparams 1 file")
    with open(onnx_path, "rb") as f:
        sha = hashlib.sha256(f.read()).hexdigest()
    for ln in lines[1:]:
        p = ln.split()
        if len(p) == 2 and p[0] == "sha256" and p[1] != sha:
            raise ValueError(f"{path}: made for another model file than {onnx_path} (sha256 {p[1][:12]}, the file has {sha[:12]})")
        if len(p) == 4 and p[0] == "range":
            ranges[p[1]] = (float(p[2]), float(p[3]))
        elif p and p[0] == "node" and len(p) == 3 and p[2] != "s8":
            raise NotImplementedError(f"{path}: mixed precision files (node {p[1]} is {p[2]})")
    return ranges


# --- the operators ---------------------------------------------------------------------

def unary_exact(act, x):
    """fv_unary_f32 on float32, transcendental functions from the C library."""
    op, a, b = act
    z = torch.zeros_like(x)
    if op == "Relu":
        return torch.where(x > 0, x, z)
    if op == "LeakyRelu":
        return torch.where(x >= 0, x, x * torch.tensor(a, dtype=torch.float32))
    if op == "Clip":
        return torch.where(x < a, torch.full_like(x, a), torch.where(x > b, torch.full_like(x, b), x))
    if op == "Elu":
        return torch.where(x > 0, x, torch.tensor(a, dtype=torch.float32) * libm("expm1f", x))
    if op == "Log":
        return libm("logf", x)
    if op == "Exp":
        return libm("expf", x)
    if op == "Tanh":
        return libm("tanhf", x)
    if op == "Sigmoid":
        return 1.0 / (1.0 + libm("expf", -x))
    if op == "Abs":
        return x.abs()
    if op == "Sqrt":
        return torch.sqrt(x)
    if op == "Neg":
        return -x
    if op == "Floor":
        return torch.floor(x)
    if op == "Identity":
        return x
    raise NotImplementedError(op)


def unary_float(act, x):
    """The same in differentiable torch ops (the gradient path)."""
    op, a, b = act
    if op == "Relu":
        return torch.relu(x)
    if op == "LeakyRelu":
        return F.leaky_relu(x, a)
    if op == "Clip":
        return torch.clamp(x, a, b)
    if op == "Elu":
        return F.elu(x, a)
    fn = {"Log": torch.log, "Exp": torch.exp, "Tanh": torch.tanh, "Sigmoid": torch.sigmoid, "Abs": torch.abs,
          "Sqrt": torch.sqrt, "Neg": torch.neg, "Floor": torch.floor, "Identity": lambda v: v}
    return fn[op](x)


def binary_float(op, a, b):
    if op == "Add":
        return a + b
    if op == "Sub":
        return a - b
    if op == "Mul":
        return a * b
    if op == "Div":
        return a / b
    if op == "Max":   # u > v || isnan(u) ? u : v
        return torch.where((a > b) | torch.isnan(a), a, b)
    if op == "Min":
        return torch.where((a < b) | torch.isnan(a), a, b)
    raise NotImplementedError(op)


def _pads(n):
    p = n.attrs.get("pads", [0, 0, 0, 0])
    return p[1], p[3], p[0], p[2]     # F.pad order: left, right, top, bottom


def conv_geometry(n):
    return dict(stride=tuple(n.attrs.get("strides", [1, 1])), dilation=tuple(n.attrs.get("dilations", [1, 1])))


def movement(n, x):
    """The data-movement operators (the same on q and on float)."""
    if n.op == "SpaceToDepth":
        return Z.space_to_depth(x, n.attrs["blocksize"])
    if n.op == "DepthToSpace":
        if n.attrs.get("mode", b"DCR") not in (b"DCR", "DCR"):
            raise NotImplementedError("DepthToSpace CRD")
        return Z.depth_to_space(x, n.attrs["blocksize"])
    if n.op == "Identity":
        return x
    if n.op in ("Resize", "Upsample"):
        return resize_nearest(n, x)
    raise NotImplementedError(n.op)


def _nearest_index(n, out_len, in_len, scale):
    ctm = n.attrs.get("coordinate_transformation_mode", b"half_pixel")
    ctm = ctm.decode() if isinstance(ctm, bytes) else ctm
    mode = n.attrs.get("nearest_mode", b"round_prefer_floor")
    mode = mode.decode() if isinstance(mode, bytes) else mode
    d = torch.arange(out_len, dtype=torch.float32)
    s32 = torch.tensor(scale, dtype=torch.float32)
    if ctm == "asymmetric":
        s = d / s32
    elif ctm == "half_pixel":
        s = (d + 0.5) / s32 - 0.5
    else:
        raise NotImplementedError(f"Resize coordinate_transformation_mode {ctm}")
    if mode == "floor":
        r = torch.floor(s)
    elif mode == "ceil":
        r = torch.ceil(s)
    elif mode == "round_prefer_ceil":
        r = torch.floor(s + 0.5)
    else:
        r = torch.where(s - torch.floor(s) == 0.5, torch.floor(s), torch.round(s))
    return torch.clamp(r.to(torch.int64), 0, in_len - 1)


def resize_nearest(n, x):
    if n.attrs.get("mode", b"nearest") not in (b"nearest", "nearest"):
        raise NotImplementedError("linear Resize")
    h, w = x.shape[-2:]
    sc = n.attrs.get("scales")
    if sc:
        oh, ow, sy, sx = int(h * sc[2]), int(w * sc[3]), sc[2], sc[3]
    else:
        oh, ow = int(n.attrs["sizes"][2]), int(n.attrs["sizes"][3])
        sy, sx = oh / h, ow / w
    iy, ix = _nearest_index(n, oh, h, sy), _nearest_index(n, ow, w, sx)
    return x[..., iy, :][..., ix]


# --- execution -------------------------------------------------------------------------

class STEMask(torch.autograd.Function):
    """Identity with the gradient zeroed where the quantized value clamped."""
    @staticmethod
    def forward(ctx, x, mask):
        ctx.save_for_backward(mask)
        return x.clone()

    @staticmethod
    def backward(ctx, g):
        (mask,) = ctx.saved_tensors
        return g * mask, None


class Value:
    """A tensor of the run: q (int64, s8 storage) or x (float32), plus the float
    path `grad` (value equal to the dequantized exact value) in training mode."""
    __slots__ = ("q", "x", "grad")

    def __init__(self, q=None, x=None, grad=None):
        self.q, self.x, self.grad = q, x, grad


class FakeQuant:
    """Fovea's int8 forward pass of a zoo module (see the module docstring)."""

    def __init__(self, module, onnx_path, fvq_path):
        self.module = module
        self.g = Graph(onnx_path, fvq_path)
        self.params = dict(module.named_parameters())
        self.buffers = dict(module.named_buffers())

    def const(self, t):
        if t in self.params:
            return self.params[t]
        if t in self.buffers:
            return self.buffers[t]
        return self.g.consts[t]

    # float views of a value: exact float32 value, and the gradient path
    def _float(self, t, v):
        if v.q is not None:
            s, zp = self.g.q[t]
            return dequantize(v.q, s, zp)
        return v.x

    def _q(self, t, v):
        if v.q is not None:
            return v.q
        s, zp = self.g.q[t]
        return quantize(v.x, s, zp)

    def _const_value(self, t):
        c = self.const(t)
        return Value(x=c.detach().to(torch.float32), grad=c.to(torch.float32))

    def run(self, feeds, states=None, train=False, state_shapes=None):
        """feeds: graph input name -> float tensor; states: state input name ->
        Value (missing: the zero state, of state_shapes[name] or the module's
        state_shapes at the frame's size).  Returns {output: Value}."""
        g = self.g
        env = {}
        state_in = {a for a, _ in g.states}
        for name in g.inputs:
            if name in state_in:
                v = (states or {}).get(name)
                if v is None:
                    v = self.zero_state(name, (state_shapes or self.state_shapes(feeds))[name])
                env[name] = v
                continue
            x = feeds[name].to(torch.float32)
            xc = torch.where(torch.isnan(x), x, torch.clamp(x, -INPUT_LIMIT, INPUT_LIMIT))
            env[name] = Value(x=xc.detach(), grad=xc if train and x.requires_grad else None)
        for n in g.nodes:
            ins = [env[t] if t in env else self._const_value(t) if t else None for t in n.inputs]
            env[n.outputs[0]] = self._node(n, ins, train)
        return {t: env[t] for t in g.outputs}

    def state_shapes(self, feeds):
        x = next(iter(feeds.values()))
        shapes = self.module.state_shapes(x.shape[-2], x.shape[-1])
        return {a: (x.shape[0], *shapes[i][1:]) for i, (a, _) in enumerate(self.g.states)}

    def zero_state(self, name, shape):
        if self.g.storage[name] == "s8":
            return Value(q=torch.full(shape, self.g.q[name][1], dtype=torch.int64))
        return Value(x=torch.zeros(shape))

    def _node(self, n, ins, train):
        y = n.outputs[0]
        if n.precision == "s8":
            out = Value(q=self._node_s8(n, ins))
        else:
            out = Value(x=self._node_f32(n, [self._float(t, v) if v is not None else None for t, v in zip(n.inputs, ins)]))
        # the float path only where a gradient can flow (not the input stage, not DeepFocus's gate)
        if train and any(v is not None and v.grad is not None and v.grad.requires_grad for v in ins):
            fl = self._node_float(n, ins)
            exact = self._float(y, out)
            if n.precision == "s8":
                s, zp = self.g.q[y]
                lo, hi = self.g.out_bounds(n)
                mask = ((fl >= s * (lo - zp)) & (fl <= s * (hi - zp))).to(fl.dtype)
                fl = STEMask.apply(fl, mask.detach())
            out.grad = exact + (fl - fl.detach())
        return out

    def _grad_in(self, t, v):
        """The float path of an input: its gradient-carrying tensor, or its exact value."""
        if v.grad is not None:
            return v.grad
        return self._float(t, v)

    def _node_float(self, n, ins):
        """The operator in float on the inputs' float paths (weights fake-quantized)."""
        xs = [self._grad_in(t, v) if v is not None else None for t, v in zip(n.inputs, ins)]
        if n.op == "Conv":
            w, b = xs[1], xs[2] if len(xs) > 2 else None
            if n.precision == "s8":
                low = self.g.conv_lowering(n, w, b)
                wdq = low["wq"].to(torch.float32) * low["sw"].view(-1, 1, 1, 1)
                w = w + (wdq - w).detach()
            y = F.conv2d(F.pad(xs[0], _pads(n)), w, b, **conv_geometry(n))
            return unary_float(n.act, y) if n.act else y
        if n.op == "MaxPool":
            return F.max_pool2d(F.pad(xs[0], _pads(n), value=-math.inf), n.attrs["kernel_shape"], n.attrs.get("strides", [1, 1]))
        if n.op == "Concat":
            return torch.cat(xs, dim=n.attrs["axis"])
        if n.op in BINARY:
            return binary_float(n.op, xs[0], xs[1])
        if n.op in UNARY:
            return unary_float(_act_of(n.op, n.attrs), xs[0])
        return movement(n, xs[0])

    def _node_f32(self, n, xs):
        if n.op == "Conv":   # never in an int8 model (Conv is core); for completeness
            b = xs[2] if len(xs) > 2 else None
            y = F.conv2d(F.pad(xs[0].double(), _pads(n)), xs[1].double(), None if b is None else b.double(), **conv_geometry(n)).float()
            return unary_exact(n.act, y) if n.act else y
        if n.op == "MaxPool":
            return F.max_pool2d(F.pad(xs[0], _pads(n), value=-math.inf), n.attrs["kernel_shape"], n.attrs.get("strides", [1, 1]))
        if n.op == "Concat":
            return torch.cat(xs, dim=n.attrs["axis"])
        if n.op in BINARY:
            return binary_float(n.op, xs[0].to(torch.float32), xs[1].to(torch.float32))
        if n.op in UNARY:
            return unary_exact(_act_of(n.op, n.attrs), xs[0])
        return movement(n, xs[0])

    def _node_s8(self, n, ins):
        g = self.g
        y = n.outputs[0]
        so, zo = g.q[y]
        if n.op == "Conv":
            x = self._q(n.inputs[0], ins[0])
            zi = g.q[n.inputs[0]][1]
            w = self.const(n.inputs[1])
            b = self.const(n.inputs[2]) if len(n.inputs) > 2 and n.inputs[2] else None
            low = g.conv_lowering(n, w, b)
            acc = F.conv2d(F.pad((x - zi).to(torch.float64), _pads(n)), low["wq"], low["bias"], **conv_geometry(n))
            acc = acc.round().to(torch.int64)
            neg = acc < 0
            m = torch.where(neg, low["mn"], low["mp"])
            sh = torch.where(neg, low["nn"], low["np"])
            v = wrap_int32(rshift_round(acc * m, sh))
            return torch.clamp(zo + v, low["lo"], low["hi"])
        if n.op == "MaxPool":
            x = self._q(n.inputs[0], ins[0]).to(torch.float64)
            r = F.max_pool2d(F.pad(x, _pads(n), value=-math.inf), n.attrs["kernel_shape"], n.attrs.get("strides", [1, 1]))
            return r.to(torch.int64)
        if n.op == "Concat":
            parts = []
            for t, v, rq in zip(n.inputs, ins, n.low["rq"]):
                q = self._q(t, v)
                parts.append(q if rq is None else requant_clamp(q - g.q[t][1], rq[0], rq[1], zo))
            return torch.cat(parts, dim=n.attrs["axis"])
        if n.op in ("Add", "Sub", "Mul", "Div"):
            qs = [n.low[f"const{k}"] if f"const{k}" in n.low else self._q(t, v)
                  for k, (t, v) in enumerate(zip(n.inputs, ins))]
            za, zb = n.low["zp"]
            a, b = qs[0] - za, qs[1] - zb
            if n.op in ("Mul", "Div"):
                return requant_clamp(a * b, n.low["rq"][0], n.low["rq"][1], zo)
            ka, kb = n.low["k"]
            sh = torch.tensor(n.low["n"], dtype=torch.int64)
            v = wrap_int32(rshift_round(a * ka + b * kb, sh))
            return torch.clamp(zo + v, -128, 127)
        if n.op in UNARY:
            return n.low["lut"][self._q(n.inputs[0], ins[0]) + 128]
        return movement(n, self._q(n.inputs[0], ins[0]))

    # --- convenience ---
    def run_exact(self, feeds, states=None):
        with torch.no_grad():
            return self.run(feeds, states, train=False)

    def output_float(self, name, v):
        return self._float(name, v)

    def next_states(self, outs):
        return {a: outs[b] for a, b in self.g.states}

    def forward(self, feeds, states=None):
        """Training mode: {output: float tensor} (exact values, STE gradients) and the next states."""
        outs = self.run(feeds, states, train=True)
        return {t: self._grad_in(t, v) for t, v in outs.items()}, self.next_states(outs)


# --- fine-tuning -----------------------------------------------------------------------

def finetune(args):
    import train as T      # the samplers and losses of the float training (read only here)
    import data as D
    model = Z.load_zoo(args.name, args.pt)
    model.train()
    onnx_path = args.onnx or os.path.join(Z.MODELS_DIR, args.name + ".onnx")
    fq = FakeQuant(model, onnx_path, args.qparams)
    torch.manual_seed(args.seed)
    opt = torch.optim.Adam(model.parameters(), lr=args.lr, betas=(0.9, 0.99))
    step, rng_state = 0, None
    if args.ckpt and os.path.exists(args.ckpt):
        blob = torch.load(args.ckpt, map_location="cpu")
        model.load_state_dict(blob["state_dict"])
        opt.load_state_dict(blob["opt"])
        step = blob["step"]
        rng_state = blob["rng"]
        print(f"resumed from {args.ckpt} at step {step}", flush=True)
    focus = isinstance(model, Z.DeepFocus)
    if focus:
        root = args.data or os.path.join(Z.ROOT, "tests", "data", "focus")
        views = [D.load_focus_view(f) for f in D.list_focus_views(root)]
        sampler = T.FocusSampler(views, crop=args.crop, seed=args.seed)
    else:
        root = args.data or os.path.join(Z.ROOT, "tests", "data", "denoise")
        seqs = [D.load_sequence(s, use_cache=not args.no_cache) for s in D.list_sequences(root)]
        sampler = T.SequenceSampler(seqs, frames=args.frames, crop=args.crop, seed=args.seed)
    if not (views if focus else seqs):
        raise SystemExit(f"fakequant finetune: {root}: no training data")
    if rng_state:    # the crops an uninterrupted run would have drawn next
        sampler.rng.setstate(rng_state["sampler"])
        torch.set_rng_state(rng_state["torch"])
    while step < args.steps:
        b = sampler.batch(args.batch)
        opt.zero_grad()
        if focus:
            feeds = {k: b[k] for k in ("color", "depth")}
            feeds.update({k: b[k] for k in ("focus", "aperture", "focal_px")})
            out, _ = fq.forward(feeds)
            loss, _ = T.focus_loss(out["color_out"], b["reference"], b["mask"])
        else:
            Tn, N, _, H, W = b["color"].shape
            states, outs = None, []
            for t in range(Tn):
                feeds = {k: b[k][t] for k in ("color", "albedo", "normal", "depth", "roughness")}
                o, states = fq.forward(feeds, states)   # the state carries its gradient path
                outs.append(o["color_out"])
            loss, _ = T.denoise_loss(torch.stack(outs, 0), b["reference"], T.FRAME_WEIGHTS[-Tn:])
        loss.backward()
        opt.step()
        step += 1
        print(f"step {step}/{args.steps} loss {loss.item():.5f}", flush=True)
        if args.ckpt and (step % args.ckpt_every == 0 or step == args.steps):
            tmp = args.ckpt + ".tmp"
            rng = {"sampler": sampler.rng.getstate(), "torch": torch.get_rng_state()}
            torch.save({"state_dict": model.state_dict(), "opt": opt.state_dict(), "step": step, "rng": rng}, tmp)
            os.replace(tmp, args.ckpt)
    Z.save_zoo(args.name, model, args.out, extra={"qat": {"steps": step, "qparams": os.path.basename(args.qparams)}})
    print(f"wrote {args.out}", flush=True)
    if args.export:
        export_with_ranges(model, args.name, args.export, args.qparams, step)


def export_with_ranges(model, name, onnx_out, fvq_in, steps):
    """The fine-tuned module as ONNX (export.py) and, beside it, the ranges the
    fine-tuning saw as its .fvq (the same tensor names, the new file's hash):
    `fovea run --precision int8` with it computes what training computed."""
    import hashlib
    import export as E
    E.export(model, onnx_out, name, {"fovea.zoo_trained": f"fakequant.py finetune: {steps} steps from {fvq_in}"})
    sha = hashlib.sha256(open(onnx_out, "rb").read()).hexdigest()
    with open(fvq_in) as f:
        lines = f.read().split("\n")
    lines = [f"model {os.path.basename(onnx_out)}" if ln.startswith("model ") else
             f"sha256 {sha}" if ln.startswith("sha256 ") else ln for ln in lines]
    fvq_out = os.path.splitext(onnx_out)[0] + ".fvq"
    with open(fvq_out + ".tmp", "w") as f:
        f.write("\n".join(lines))
    os.replace(fvq_out + ".tmp", fvq_out)
    print(f"wrote {onnx_out} and {fvq_out} (the ranges of {fvq_in})", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="fakequant.py")
    sub = ap.add_subparsers(dest="cmd", required=True)
    f = sub.add_parser("finetune", help="quantization-aware fine-tuning (STE) of a zoo .pt")
    f.add_argument("name", choices=list(Z.ZOO))
    f.add_argument("--qparams", required=True, help="the .fvq of fovea calibrate for the model's ONNX file")
    f.add_argument("--pt", default=None, help="the starting weights (default models/<name>.pt)")
    f.add_argument("--onnx", default=None, help="the ONNX file the .fvq belongs to (default models/<name>.onnx)")
    f.add_argument("--data", default=None, help="training data (default: the tests/data fixtures)")
    f.add_argument("--steps", type=int, default=100)
    f.add_argument("--batch", type=int, default=2)
    f.add_argument("--crop", type=int, default=32)
    f.add_argument("--frames", type=int, default=3, help="denoisers: frames per training window")
    f.add_argument("--lr", type=float, default=1e-4)
    f.add_argument("--seed", type=int, default=0)
    f.add_argument("--ckpt", default=None, help="checkpoint file: resumed from when it exists")
    f.add_argument("--ckpt-every", type=int, default=10)
    f.add_argument("--no-cache", action="store_true", help="denoisers: read the EXR frames, write no data/cache")
    f.add_argument("--out", required=True, help="the fine-tuned .pt")
    f.add_argument("--export", default=None, metavar="OUT.onnx",
                   help="also export OUT.onnx and OUT.fvq (the ranges fine-tuning used, tied to OUT.onnx)")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    try:
        finetune(a)
    except (OSError, ValueError, NotImplementedError) as e:   # bad input: one line, not a traceback
        raise SystemExit(f"fakequant.py {a.cmd}: {e}")


if __name__ == "__main__":
    main()
