"""Seed corpora and dictionaries for the libFuzzer targets, written under
build/fuzz/ (never committed; scripts/fuzz.sh runs this when they are missing).

  /usr/bin/python3 tests/fuzz/make_seeds.py [OUT]      (default build/fuzz)

  seeds/onnx           tiny zoo models (rdae, unet, deepfocus at width 2) exported as
                       the zoo exports them, and one small graph per operator family
  seeds/exr            small frames: every compression, scanline and tiled, half,
                       float and uint channels, the fixtures' layers and attributes
  seeds/npy            every dtype and version numpy writes, Fortran, big-endian, 0-d
  seeds/fvq            a calibrated .fvq of models/rdae8.onnx (fovea calibrate, when
                       build/host/fovea exists), a mixed one, edge-case ranges
  seeds/fvq_parse      .fvq files for fuzz_fvq_parse's fixed hand-built graph: every
                       line kind, good and bad
  seeds/budget         budgets/budgets.txt and variants
  seeds/trace          model_run_profile-style traces
  seeds/frame_convert  a 16-byte description + frame bytes per pixel format
  onnx.dict, trace.dict, fvq.dict, fvq_parse.dict
"""
import hashlib
import io
import json
import os
import struct
import subprocess
import sys
import warnings

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
OUT = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else os.path.join(ROOT, "build", "fuzz"))


def put(target, name, data):
    d = os.path.join(OUT, "seeds", target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())


# --- ONNX ---------------------------------------------------------------------------
def onnx_seeds():
    import onnx
    from onnx import TensorProto, helper, numpy_helper
    import torch
    torch.set_num_threads(1)
    sys.path.insert(0, os.path.join(ROOT, "host_tools", "zoo"))
    import export as E
    import models as Z
    tmp = os.path.join(OUT, "tmp")
    os.makedirs(tmp, exist_ok=True)
    torch.manual_seed(0)
    tiny = {
        "rdae_tiny": Z.DenoiseUNet(base=2, levels=2, recurrent=True, residual=True),
        "unet_tiny": Z.DenoiseUNet(base=2, levels=1, recurrent=False, residual=False),
        "deepfocus_tiny": Z.DeepFocus(width=2, depth=3),
        # the zoo's form: gate, fixed disk blurs and the focal_px input
        "deepfocus_gated_tiny": Z.DeepFocus(width=2, depth=3, gated=True, radii=(1, 2)),
    }
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name, m in tiny.items():
            p = os.path.join(tmp, name + ".onnx")
            E.export(m, p, name, h=8, w=8)
            put("onnx", name + ".onnx", open(p, "rb").read())

    def model(nodes, inputs, outputs, inits=(), opset=13, meta=None):
        g = helper.make_graph(nodes, "g", inputs, outputs, initializer=list(inits))
        m = helper.make_model(g, opset_imports=[helper.make_opsetid("", opset)])
        for k, v in (meta or {}).items():
            p = m.metadata_props.add()
            p.key, p.value = k, v
        return m.SerializeToString()

    def vi(name, shape):
        return helper.make_tensor_value_info(name, TensorProto.FLOAT, shape)

    X = vi("x", [1, 2, "height", "width"])
    rng = np.random.default_rng(0)
    w = numpy_helper.from_array(rng.standard_normal((2, 2, 3, 3)).astype(np.float32), "w")
    b = numpy_helper.from_array(np.zeros(2, np.float32), "b")
    seeds = {}
    seeds["conv"] = model([helper.make_node("Conv", ["x", "w", "b"], ["y"], pads=[1, 1, 1, 1], strides=[1, 1],
                                            dilations=[1, 1], kernel_shape=[3, 3], group=1),
                           helper.make_node("LeakyRelu", ["y"], ["z"], alpha=0.1)],
                          [X], [vi("z", None)], [w, b])
    seeds["pool"] = model([helper.make_node("MaxPool", ["x"], ["y"], kernel_shape=[2, 2], strides=[2, 2], ceil_mode=1),
                           helper.make_node("AveragePool", ["y"], ["z"], kernel_shape=[3, 3], pads=[1, 1, 1, 1],
                                            count_include_pad=1)], [X], [vi("z", None)])
    scales = numpy_helper.from_array(np.array([1, 1, 2, 2], np.float32), "s")
    seeds["resize"] = model([helper.make_node("Resize", ["x", "", "s"], ["y"], mode="nearest",
                                              coordinate_transformation_mode="asymmetric", nearest_mode="floor"),
                             helper.make_node("Resize", ["y", "", "s"], ["z"], mode="linear",
                                              coordinate_transformation_mode="half_pixel")],
                            [X], [vi("z", None)], [scales])
    seeds["shuffle"] = model([helper.make_node("SpaceToDepth", ["x"], ["y"], blocksize=2),
                              helper.make_node("DepthToSpace", ["y"], ["z"], blocksize=2, mode="CRD")],
                             [X], [vi("z", None)])
    pads = numpy_helper.from_array(np.array([0, 0, 1, 2, 0, 0, 2, 1], np.int64), "p")
    st = numpy_helper.from_array(np.array([0, 1], np.int64), "st")
    en = numpy_helper.from_array(np.array([1, 9999], np.int64), "en")
    ax = numpy_helper.from_array(np.array([1, 3], np.int64), "ax")
    seeds["pad_slice"] = model([helper.make_node("Pad", ["x", "p"], ["y"], mode="constant"),
                                helper.make_node("Slice", ["y", "st", "en", "ax"], ["z"])],
                               [X], [vi("z", None)], [pads, st, en, ax])
    c = numpy_helper.from_array(np.array([0.5], np.float32), "c")
    un = [helper.make_node(op, ["x"], [f"u{i}"]) for i, op in enumerate(
        ["Relu", "Tanh", "Sigmoid", "Exp", "Abs", "Sqrt", "Neg", "Floor", "Identity"])]
    un.append(helper.make_node("Elu", ["u0"], ["e"], alpha=1.0))
    un.append(helper.make_node("Clip", ["e", "", ""], ["cl"]))
    un.append(helper.make_node("Log", ["cl"], ["lg"]))
    un.append(helper.make_node("Pow", ["u4", "c"], ["pw"]))
    bins = [helper.make_node(op, [a, bb], [f"b{i}"]) for i, (op, a, bb) in enumerate(
        [("Add", "lg", "pw"), ("Sub", "b0", "c"), ("Mul", "b1", "u1"), ("Div", "b2", "c"), ("Max", "b3", "u2"),
         ("Min", "b4", "u3")])]
    cat = helper.make_node("Concat", ["b5", "u8", "u7"], ["z"], axis=1)
    seeds["elementwise"] = model(un + bins + [cat], [X], [vi("z", None)], [c])
    seeds["softmax"] = model([helper.make_node("Softmax", ["x"], ["z"], axis=1)], [X], [vi("z", None)])
    shp = numpy_helper.from_array(np.array([1, -1], np.int64), "shp")
    seeds["shape_chain"] = model([
        helper.make_node("Shape", ["x"], ["sh"]),
        helper.make_node("Constant", [], ["i2"], value=numpy_helper.from_array(np.array(2, np.int64))),
        helper.make_node("Gather", ["sh", "i2"], ["h"], axis=0),
        helper.make_node("Unsqueeze", ["h", "zero"], ["h1"]),
        helper.make_node("Cast", ["h1"], ["hf"], to=TensorProto.FLOAT),
        helper.make_node("ConstantOfShape", ["h1"], ["ones"], value=numpy_helper.from_array(np.array([1.0], np.float32))),
        helper.make_node("Reshape", ["x", "shp"], ["flat"]),
        helper.make_node("Flatten", ["x"], ["fl"], axis=1),
        helper.make_node("Transpose", ["x"], ["tr"], perm=[0, 1, 2, 3]),
        helper.make_node("Squeeze", ["tr", "zero"], ["sq"]),
        helper.make_node("Unsqueeze", ["sq", "zero"], ["z"]),
    ], [X], [vi("z", None)], [shp, numpy_helper.from_array(np.array([0], np.int64), "zero")])
    seeds["recurrent"] = model([helper.make_node("Add", ["x", "state_in.0"], ["state_out.0"]),
                                helper.make_node("Relu", ["state_out.0"], ["y"])],
                               [X, vi("state_in.0", [1, 2, "height", "width"])],
                               [vi("y", None), vi("state_out.0", None)],
                               meta={"fovea.state": "state_in.0:state_out.0", "fovea.bind.x": "color.R,color.G",
                                     "fovea.bind.y": "color.R,color.G"})
    bn = [numpy_helper.from_array(v.astype(np.float32), n) for n, v in
          [("g", np.ones(2)), ("be", np.zeros(2)), ("mu", np.zeros(2)), ("var", np.ones(2))]]
    seeds["batchnorm_opset9"] = model([helper.make_node("Conv", ["x", "w"], ["y"], kernel_shape=[3, 3], pads=[1, 1, 1, 1]),
                                       helper.make_node("BatchNormalization", ["y", "g", "be", "mu", "var"], ["z"],
                                                        epsilon=1e-5),
                                       helper.make_node("Dropout", ["z"], ["d"]),
                                       helper.make_node("Upsample", ["d", "s"], ["u"], mode="nearest")],
                                      [X], [vi("u", None)], [w, scales] + bn, opset=9)
    seeds["mod_fp16_data"] = model([helper.make_node("Mod", ["x", "h16"], ["y"], fmod=0)], [X], [vi("y", None)],
                                   [helper.make_tensor("h16", TensorProto.FLOAT16, [1], [0.5])])
    for k, v in seeds.items():
        put("onnx", k + ".onnx", v)
    words = sorted({l.split('"')[1] for l in open(os.path.join(ROOT, "codegen", "ops.def")) if l.startswith("FV_OP(")})
    words += ["kernel_shape", "strides", "pads", "dilations", "group", "ceil_mode", "count_include_pad", "alpha",
              "beta", "epsilon", "axis", "blocksize", "perm", "mode", "coordinate_transformation_mode",
              "nearest_mode", "half_pixel", "asymmetric", "align_corners", "pytorch_half_pixel", "nearest",
              "linear", "DCR", "CRD", "constant", "fovea.state", "fovea.bind.", "state_in.0", "state_out.0",
              "height", "width", "ai.onnx", "value", "value_floats", "value_ints", "to", "axes"]
    with open(os.path.join(OUT, "onnx.dict"), "w") as f:
        for wd in words:
            f.write('"%s"\n' % wd)


# --- EXR ----------------------------------------------------------------------------
def exr_seeds():
    import OpenImageIO as oiio
    tmp = os.path.join(OUT, "tmp")
    os.makedirs(tmp, exist_ok=True)
    rng = np.random.default_rng(1)
    names = ["albedo.R", "albedo.G", "albedo.B", "color.R", "color.G", "color.B", "depth.Z", "normal.X", "normal.Y",
             "normal.Z", "roughness.Y"]
    k = 0
    for comp in ["none", "rle", "zips", "zip", "piz", "pxr24", "b44", "b44a", "dwaa", "dwab"]:
        for tiled, fmt, (w, h), chans in [(False, "half", (8, 8), names), (True, "float", (5, 3), names[3:7]),
                                          (False, "uint", (4, 2), ["Y"]), (True, "half", (9, 7), ["R", "G", "B"])]:
            if fmt == "uint" and comp in ("b44", "b44a", "dwaa", "dwab"):
                continue
            spec = oiio.ImageSpec(w, h, len(chans), fmt)
            spec.channelnames = tuple(chans)
            spec.attribute("compression", comp)
            spec.attribute("fovea.focus_distance", 1.25)
            spec.attribute("fovea.aperture_radius", 0.01)
            if tiled:
                spec.tile_width, spec.tile_height = 4, 4
            p = os.path.join(tmp, f"s{k}.exr")
            o = oiio.ImageOutput.create(p)
            o.open(p, spec)
            px = rng.random((h, w, len(chans))).astype(np.float32) * 4
            if fmt == "uint":
                px = (px * 1000).astype(np.uint32)
            o.write_image(px)
            o.close()
            put("exr", f"{comp}_{'tiled' if tiled else 'scan'}_{fmt}.exr", open(p, "rb").read())
            k += 1
    # a crop of a fixture frame, as the project's own writer stores frames
    src = os.path.join(ROOT, "tests", "data", "denoise", "seq_09001", "frame_000.exr")
    inp = oiio.ImageInput.open(src)
    spec = inp.spec()
    px = inp.read_image(format="float")[:8, :8]
    inp.close()
    s2 = oiio.ImageSpec(8, 8, spec.nchannels, "half")
    s2.channelnames = spec.channelnames
    s2.attribute("compression", "zip")
    p = os.path.join(tmp, "fixture_crop.exr")
    o = oiio.ImageOutput.create(p)
    o.open(p, s2)
    o.write_image(px)
    o.close()
    put("exr", "fixture_crop.exr", open(p, "rb").read())


# --- .npy ---------------------------------------------------------------------------
def npy_seeds():
    arrays = {
        "f4": np.arange(12, dtype=np.float32).reshape(1, 3, 2, 2),
        "f8": np.linspace(-1, 1, 6).reshape(2, 3),
        "f2": np.array([0.5, -2, 65504, 6e-8], np.float16),
        "i4": np.array([[1, -2], [3, 4]], np.int32),
        "i8": np.array([1, 2, 3], np.int64),
        "u1": np.arange(16, dtype=np.uint8).reshape(4, 4),
        "scalar": np.float32(3.5),
        "empty": np.zeros((0, 3), np.float32),
        "fortran": np.asfortranarray(np.ones((2, 3), np.float32)),
        "bigendian": np.ones(3, ">f4"),
        "rank5": np.zeros((1, 1, 1, 2, 2), np.float32),
        "special": np.array([np.nan, np.inf, -np.inf, 1e-45], np.float32),
    }
    for name, a in arrays.items():
        for ver in [(1, 0), (2, 0), (3, 0)]:
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asanyarray(a), version=ver)
            put("npy", f"{name}_v{ver[0]}.npy", buf.getvalue())
    hdr = b"{'descr': '<f4', 'fortran_order': False, 'shape': (4294967296, 4294967296), }"
    put("npy", "huge_dims.npy", b"\x93NUMPY\x01\x00" + struct.pack("<H", len(hdr)) + hdr)


# --- .fvq ---------------------------------------------------------------------------
def fvq_seeds():
    import onnx
    model = os.path.join(ROOT, "models", "rdae8.onnx")
    sha = hashlib.sha256(open(model, "rb").read()).hexdigest()
    fovea = os.environ.get("FOVEA_BIN", os.path.join(ROOT, "build", "host", "fovea"))
    tmp = os.path.join(OUT, "tmp")
    os.makedirs(tmp, exist_ok=True)
    calibrated = None
    if os.access(fovea, os.X_OK):
        q = os.path.join(tmp, "rdae8.fvq")
        frames = os.path.join(ROOT, "tests", "data", "denoise", "seq_09001", "frame_00[01].exr")
        r = subprocess.run([fovea, "calibrate", model, "--frames", frames, "-o", q], capture_output=True, text=True)
        if r.returncode == 0:
            calibrated = open(q).read()
            put("fvq", "calibrated.fvq", calibrated)
    m = onnx.load(model)
    tensors = [i.name for i in m.graph.input] + [o for n in m.graph.node for o in n.output]
    convs = [n.name for n in m.graph.node if n.op_type == "Conv"]
    head = f"fovea-qparams 1\nmodel rdae8.onnx\nsha256 {sha}\nmethod minmax\nframes 1\n"
    body = "".join(f"range {t} -1 4\n" for t in tensors)
    put("fvq", "synthetic.fvq", head + "precision int8\n" + body + "end\n")
    mixed = "".join(f"node {c} {'f16' if i % 2 else 's8'}\n" for i, c in enumerate(convs))
    base = calibrated if calibrated else head + "precision int8\n" + body + "end\n"
    put("fvq", "mixed.fvq", base.replace("precision int8", "precision mixed").replace("\nend\n", "\n" + mixed + "end\n"))
    edge = "".join(f"range {t} {lo} {hi}\n" for t, (lo, hi) in
                   zip(tensors, [(0, 0), (-1e-30, 1e-30), (-3e38, 3e38), (5, 5), (-1e-45, 0), (1e20, 1e21)] * 100))
    put("fvq", "edge_ranges.fvq", head + "precision int8\n" + edge + "f16-overflow x 70000\n# comment\nend\n")
    put("fvq", "other_model.fvq", head.replace(sha, "0" * 64) + "precision int8\nend\n")
    fvq_dict("fvq", sha, tensors, convs)


FVQ_WORDS = ["fovea-qparams", "model", "sha256", "method", "minmax", "percentile", "frames", "precision", "int8",
             "mixed", "range", "node", "s8", "f16", "f32", "f16-overflow", "end", "#", "nan", "inf", "-inf", "0x1p-149",
             "3.4028235e38", "1e-45", "2147483648", "-0"]


def fvq_dict(name, sha, tensors, nodes):
    with open(os.path.join(OUT, name + ".dict"), "w") as f:
        for wd in FVQ_WORDS + [sha] + tensors + nodes:
            f.write('"%s"\n' % wd.replace("\\", "\\\\").replace('"', '\\"'))


# fuzz_fvq_parse's graph (tests/fuzz/fuzz_fvq_parse.c): its "model" is these bytes
FVQ_PARSE_MODEL = b"fovea fuzz_fvq_parse: the graph a .fvq seed is tied to, version 1\n"
FVQ_PARSE_TENSORS = ["color", "albedo", "state_in.0", "w0", "b0", "/enc0/Conv_output_0", "/enc0/Relu_output_0",
                     "/dec0/Conv_output_0", "/dec0/Add_output_0", "state_out.0", "output", "/dead/Add_output_0"]
FVQ_PARSE_NODES = ["/enc0/Conv", "/enc0/Relu", "/dec0/Conv", "/dec0/Add", "/dead/Add"]


def fvq_parse_seeds():
    sha = hashlib.sha256(FVQ_PARSE_MODEL).hexdigest()
    head = f"fovea-qparams 1\nmodel fuzz.onnx\nsha256 {sha}\nmethod percentile\nframes 24\n"
    ranges = "".join(f"range {t} {-0.5 * i:.9g} {1.5 + i / 7:.9g}\n" for i, t in enumerate(FVQ_PARSE_TENSORS))
    nodes = "".join(f"node {n} {['s8', 'f16', 'f32'][i % 3]}\n" for i, n in enumerate(FVQ_PARSE_NODES[:4]))
    seeds = {
        "int8": head + "precision int8\n" + ranges + "end\n",
        "mixed": head + "precision mixed\n" + ranges + nodes + "f16-overflow /dec0/Add_output_0 70000\nend\n",
        "comments_blank_crlf": "fovea-qparams 1\r\n\n# a comment\n" + head.split("\n", 1)[1].replace("\n", "\r\n") +
                               "range color 0 1\r\nend\r\ntrailing after end\n",
        "edge_ranges": head + "".join(f"range {t} {lo} {hi}\n" for t, (lo, hi) in zip(FVQ_PARSE_TENSORS, [
            (0, 0), (-1e-30, 1e-30), (-3.4028235e38, 3.4028235e38), (5, 5), (-1e-45, 0), ("0x1p-149", "0x1p3"),
            ("-0", "+0"), ("1e20", "1e21"), (-1, "1e39"), ("nan", 1), (2, 1)])) + "end\n",
        "dead_node": head + "precision mixed\nnode /dead/Add f16\nend\n",
        "unknown_tensor": head + "range nosuch 0 1\nend\n",
        "bad_precision": head + "precision mixed\nnode /enc0/Conv s4\nend\n",
        "frames_overflow": head.replace("frames 24", "frames 2147483648") + "end\n",
        "no_sha": "fovea-qparams 1\nmodel fuzz.onnx\nrange color 0 1\nend\n",
        "other_model": head.replace(sha, "0" * 64) + "end\n",
        "truncated": head + ranges[:-20],
        "version2": "fovea-qparams 2\n" + head.split("\n", 1)[1] + "end\n",
        "long_line": head + "range " + "x" * 3000 + " 0 1\nend\n",
        "extra_fields": head + "range color 0 1 2\nend 1\n",
    }
    for k, v in seeds.items():
        put("fvq_parse", k + ".fvq", v)
    fvq_dict("fvq_parse", sha, FVQ_PARSE_TENSORS, FVQ_PARSE_NODES)


# --- budgets and traces --------------------------------------------------------------
def budget_seeds():
    src = os.path.join(ROOT, "budgets", "budgets.txt")
    if os.path.exists(src):
        put("budget", "budgets.txt", open(src, "rb").read())
    put("budget", "small.txt", "version 1\nbudget rdae8 xr2 1280x720 int8 8.0 # the headset\n"
                               "budget deepfocus a53 640x360 mixed 2.5\n")
    put("budget", "bad.txt", "budget rdae8 xr2 1280x720 int8 8.0\nversion 2\n")


def trace_seeds():
    ev = [{"name": "thread_name", "ph": "M", "pid": 1, "tid": 1, "args": {"name": "main"}}]
    t = 0.0
    for f in range(4):
        ev.append({"name": f"frame {f}", "cat": "frame", "ph": "X", "pid": 1, "tid": 1, "ts": t, "dur": 30.0})
        for s in range(3):
            ev.append({"name": f"/conv{s}", "cat": "Conv", "ph": "X", "pid": 1, "tid": 1, "ts": t + 1 + 9 * s,
                       "dur": 8.0 + f, "args": {"step": s, "macs": 1000 * s}})
        t += 40.0
    obj = {"displayTimeUnit": "ms", "otherData": {"model": "rdae8", "precision": "int8"}, "traceEvents": ev}
    put("trace", "profile.json", json.dumps(obj, indent=1))
    put("trace", "bare_array.json", json.dumps(ev))
    put("trace", "escapes.json", '{"traceEvents": [{"name": "a\\u00e9\\n\\"", "cat": "frame", "ph": "X", '
                                 '"ts": 1e3, "dur": -0.0, "args": {"step": 1.5e300}}], "x": [true, false, null]}')
    with open(os.path.join(OUT, "trace.dict"), "w") as f:
        for wd in ["traceEvents", "name", "cat", "ph", "ts", "dur", "args", "step", "macs", "frame", "X", "M",
                   "otherData", "model", "precision", "displayTimeUnit", "true", "false", "null", "\\u0000", "1e308"]:
            f.write('"%s"\n' % wd.replace("\\", "\\\\").replace('"', '\\"'))


def frame_convert_seeds():
    rng = np.random.default_rng(2)
    for fmt, name in enumerate(["yuyv", "uyvy", "nv12", "rgb24"]):
        for w, h, ch, ow, oh in [(8, 4, 3, 8, 4), (7, 5, 1, 3, 9), (16, 2, 3, 4, 4)]:
            rb = {0: (w + 1) // 2 * 4, 1: (w + 1) // 2 * 4, 2: w, 3: 3 * w}[fmt]
            n = rb * h + (rb * ((h + 1) // 2) if fmt == 2 else 0)
            hdr = bytes([fmt]) + struct.pack("<HH", w + 8, h + 8) + bytes([0, 0, 0, fmt % 2, fmt % 2, ch]) + \
                struct.pack("<HH", ow + 2, oh + 2) + b"\0"
            put("frame_convert", f"{name}_{w}x{h}_c{ch}.bin", hdr + rng.integers(0, 256, n, dtype=np.uint8).tobytes())


if __name__ == "__main__":
    for fn in [npy_seeds, budget_seeds, trace_seeds, frame_convert_seeds, fvq_parse_seeds, exr_seeds, fvq_seeds,
               onnx_seeds]:
        try:
            fn()
        except Exception as e:  # one missing module should not lose the other corpora
            print(f"make_seeds: {fn.__name__}: {type(e).__name__}: {e}", file=sys.stderr)
            raise
    print(f"seeds in {OUT}/seeds")
