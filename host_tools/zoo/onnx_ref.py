"""A small numpy interpreter for the ONNX op subset Fovea imports.

No onnxruntime exists for Debian's Python here and onnx 1.12 has no
onnx.reference, so this is how the zoo checks that an exported file computes
what the torch module computes:

    from onnx_ref import run
    outs = run("models/rdae8.onnx", {"color": ..., ...})   # dict name -> array

float32 throughout (Conv accumulates in float64).  Not fast; fine for
frames up to a few hundred pixels.
"""
import numpy as np
import onnx
from onnx import numpy_helper


def _attrs(node):
    return {a.name: onnx.helper.get_attribute_value(a) for a in node.attribute}


def _conv(x, w, b, a):
    n, c, h, wd = x.shape
    oc, ic, kh, kw = w.shape
    if a.get("group", 1) != 1:
        raise NotImplementedError("grouped Conv")
    pads = a.get("pads", [0, 0, 0, 0])
    sh, sw = a.get("strides", [1, 1])
    dh, dw = a.get("dilations", [1, 1])
    xp = np.pad(x, ((0, 0), (0, 0), (pads[0], pads[2]), (pads[1], pads[3])))
    oh = (xp.shape[2] - dh * (kh - 1) - 1) // sh + 1
    ow = (xp.shape[3] - dw * (kw - 1) - 1) // sw + 1
    out = np.zeros((n, oc, oh, ow), np.float64)
    w64 = w.astype(np.float64)
    for i in range(kh):
        for j in range(kw):
            patch = xp[:, :, i * dh: i * dh + sh * (oh - 1) + 1: sh,
                       j * dw: j * dw + sw * (ow - 1) + 1: sw].astype(np.float64)
            out += np.einsum("nchw,oc->nohw", patch, w64[:, :, i, j], optimize=True)
    if b is not None:
        out += b.reshape(1, -1, 1, 1)
    return out.astype(np.float32)


def _pool(x, a, kind):
    kh, kw = a["kernel_shape"]
    sh, sw = a.get("strides", [1, 1])
    pads = a.get("pads", [0, 0, 0, 0])
    if a.get("ceil_mode", 0) or (any(pads) and kind != "max"):
        raise NotImplementedError("ceil or padded average pooling")
    if any(pads):  # max pooling: the padding never wins (ONNX pads with -inf)
        x = np.pad(x, ((0, 0), (0, 0), (pads[0], pads[2]), (pads[1], pads[3])),
                   constant_values=-np.inf)
    n, c, h, w = x.shape
    oh, ow = (h - kh) // sh + 1, (w - kw) // sw + 1
    acc = None
    for i in range(kh):
        for j in range(kw):
            p = x[:, :, i: i + sh * (oh - 1) + 1: sh, j: j + sw * (ow - 1) + 1: sw]
            if acc is None:
                acc = p.copy() if kind == "max" else p.astype(np.float64)
            elif kind == "max":
                acc = np.maximum(acc, p)
            else:
                acc = acc + p
    if kind == "avg":
        acc = (acc / (kh * kw)).astype(np.float32)
    return acc


def _resize(x, roi, scales, sizes, a):
    if scales is not None and scales.size:
        oh, ow = int(x.shape[2] * scales[2]), int(x.shape[3] * scales[3])
        sy, sx = float(scales[2]), float(scales[3])
    else:
        oh, ow = int(sizes[2]), int(sizes[3])
        sy, sx = oh / x.shape[2], ow / x.shape[3]
    mode = a.get("mode", b"nearest").decode()
    ctm = a.get("coordinate_transformation_mode", b"half_pixel").decode()

    def src(o, s, n):
        o = np.arange(o, dtype=np.float64)
        if ctm == "asymmetric":
            return o / s
        if ctm in ("half_pixel", "pytorch_half_pixel"):
            return (o + 0.5) / s - 0.5
        if ctm == "align_corners":
            return o * (n - 1) / max(o.size - 1, 1)
        raise NotImplementedError(ctm)

    ys, xs = src(oh, sy, x.shape[2]), src(ow, sx, x.shape[3])
    if mode == "nearest":
        nm = a.get("nearest_mode", b"round_prefer_floor").decode()
        f = {"floor": np.floor, "ceil": np.ceil,
             "round_prefer_floor": lambda v: np.ceil(v - 0.5),
             "round_prefer_ceil": lambda v: np.floor(v + 0.5)}[nm]
        yi = np.clip(f(ys).astype(int), 0, x.shape[2] - 1)
        xi = np.clip(f(xs).astype(int), 0, x.shape[3] - 1)
        return x[:, :, yi][:, :, :, xi]
    if mode == "linear":
        ys, xs = np.clip(ys, 0, x.shape[2] - 1), np.clip(xs, 0, x.shape[3] - 1)
        y0, x0 = np.floor(ys).astype(int), np.floor(xs).astype(int)
        y1, x1 = np.minimum(y0 + 1, x.shape[2] - 1), np.minimum(x0 + 1, x.shape[3] - 1)
        wy, wx = (ys - y0)[:, None], (xs - x0)[None, :]
        g = lambda yy, xx: x[:, :, yy][:, :, :, xx]
        return ((1 - wy) * ((1 - wx) * g(y0, x0) + wx * g(y0, x1)) +
                wy * ((1 - wx) * g(y1, x0) + wx * g(y1, x1))).astype(np.float32)
    raise NotImplementedError(mode)


def _d2s(x, r, mode):
    n, c, h, w = x.shape
    if mode == "DCR":
        t = x.reshape(n, r, r, c // (r * r), h, w).transpose(0, 3, 4, 1, 5, 2)
    else:
        t = x.reshape(n, c // (r * r), r, r, h, w).transpose(0, 1, 4, 2, 5, 3)
    return t.reshape(n, c // (r * r), h * r, w * r)


def _s2d(x, r):
    n, c, h, w = x.shape
    t = x.reshape(n, c, h // r, r, w // r, r).transpose(0, 3, 5, 1, 2, 4)
    return t.reshape(n, c * r * r, h // r, w // r)


def _softmax(x, axis):
    e = np.exp(x - x.max(axis=axis, keepdims=True))
    return e / e.sum(axis=axis, keepdims=True)


def _kernel_apply(x, w, k):
    """ai.fovea.KernelApply (kernel_apply.py): edge padding, taps row-major."""
    r = (k - 1) // 2
    h, wd = x.shape[2], x.shape[3]
    xp = np.pad(x, ((0, 0), (0, 0), (r, r), (r, r)), mode="edge").astype(np.float64)
    y = np.zeros(x.shape, np.float64)
    for t in range(k * k):
        dy, dx = t // k, t % k
        y += w[:, t:t + 1].astype(np.float64) * xp[:, :, dy:dy + h, dx:dx + wd]
    return y


def run(model, feeds, outputs=None):
    """Evaluates `model` (path or ModelProto) on `feeds` (name -> array).
    Returns a dict of the graph outputs (or of the names in `outputs`)."""
    m = onnx.load(model) if isinstance(model, str) else model
    env = {t.name: numpy_helper.to_array(t) for t in m.graph.initializer}
    for k, v in feeds.items():
        env[k] = np.asarray(v)
    env[""] = None
    for node in m.graph.node:
        a = _attrs(node)
        x = [env[i] if i else None for i in node.input]
        op = node.op_type
        if node.domain == "ai.fovea":
            op = "ai.fovea." + op
        elif node.domain not in ("", "ai.onnx"):
            raise NotImplementedError(node.domain + "." + op)
        if op == "Constant":
            y = numpy_helper.to_array(a["value"])
        elif op == "Conv":
            y = _conv(x[0], x[1], x[2] if len(x) > 2 else None, a)
        elif op == "Relu":
            y = np.maximum(x[0], 0)
        elif op == "LeakyRelu":
            al = np.float32(a.get("alpha", 0.01))
            y = np.where(x[0] >= 0, x[0], x[0] * al)
        elif op == "Elu":
            al = np.float32(a.get("alpha", 1.0))
            y = np.where(x[0] > 0, x[0], al * (np.exp(np.minimum(x[0], 0)) - 1))
        elif op == "Tanh":
            y = np.tanh(x[0])
        elif op == "Sigmoid":
            y = 1 / (1 + np.exp(-x[0]))
        elif op == "Clip":
            y = x[0]
            if len(x) > 1 and x[1] is not None:
                y = np.maximum(y, x[1])
            if len(x) > 2 and x[2] is not None:
                y = np.minimum(y, x[2])
        elif op == "MaxPool":
            y = _pool(x[0], a, "max")
        elif op == "AveragePool":
            y = _pool(x[0], a, "avg")
        elif op == "Resize":
            y = _resize(x[0], x[1] if len(x) > 1 else None, x[2] if len(x) > 2 else None,
                        x[3] if len(x) > 3 else None, a)
        elif op == "Concat":
            y = np.concatenate(x, axis=a["axis"])
        elif op in ("Add", "Sub", "Mul", "Div", "Pow", "Max", "Min"):
            f = {"Add": np.add, "Sub": np.subtract, "Mul": np.multiply, "Div": np.divide,
                 "Pow": np.power, "Max": np.maximum, "Min": np.minimum}[op]
            y = x[0]
            for z in x[1:]:
                y = f(y, z)
        elif op == "Log":
            y = np.log(x[0])
        elif op == "Exp":
            y = np.exp(x[0])
        elif op == "SpaceToDepth":
            y = _s2d(x[0], a["blocksize"])
        elif op == "DepthToSpace":
            y = _d2s(x[0], a["blocksize"], a.get("mode", b"DCR").decode())
        elif op == "Softmax":
            y = _softmax(x[0], a.get("axis", -1))  # opset 13 (the zoo's): one axis, default -1
        elif op == "ai.fovea.KernelApply":
            y = _kernel_apply(x[0], x[1], a["kernel_size"])
        elif op == "Identity":
            y = x[0]
        elif op == "Reshape":
            shape = [int(s) for s in x[1]]
            shape = [x[0].shape[i] if s == 0 else s for i, s in enumerate(shape)]
            y = x[0].reshape(shape)
        elif op == "Transpose":
            y = x[0].transpose(a.get("perm"))
        elif op == "Shape":
            y = np.array(x[0].shape, np.int64)
        elif op == "Gather":
            y = np.take(x[0], x[1], axis=a.get("axis", 0))
        elif op == "Unsqueeze":
            y = x[0]
            for ax in sorted(int(v) for v in x[1]):
                y = np.expand_dims(y, ax)
        elif op == "Cast":
            to = onnx.helper.tensor_dtype_to_np_dtype(a["to"])
            y = x[0].astype(to)
        elif op == "Slice":
            st, en = x[1], x[2]
            axes = x[3] if len(x) > 3 and x[3] is not None else range(len(st))
            steps = x[4] if len(x) > 4 and x[4] is not None else [1] * len(st)
            sl = [slice(None)] * x[0].ndim
            for s, e, ax, sp in zip(st, en, axes, steps):
                sl[int(ax)] = slice(int(s), int(e), int(sp))
            y = x[0][tuple(sl)]
        elif op == "Pad":
            p = [int(v) for v in x[1]]
            k = len(p) // 2
            val = x[2] if len(x) > 2 and x[2] is not None else 0
            if a.get("mode", b"constant") != b"constant":
                raise NotImplementedError("Pad mode")
            y = np.pad(x[0], [(p[i], p[i + k]) for i in range(k)], constant_values=val)
        else:
            raise NotImplementedError(op)
        if isinstance(y, np.ndarray) and y.dtype == np.float64:
            y = y.astype(np.float32)
        env[node.output[0]] = y
    names = outputs or [o.name for o in m.graph.output]
    return {n: env[n] for n in names}
