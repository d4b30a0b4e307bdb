"""Inputs and int8 QDQ models for bench/peers/ort_bench.js.

    /usr/bin/python3 bench/peers/ort_prep.py --out build/bench/ort [--size 1280x720]
        [--models rdae8,...] [--act s8,u8]

For each zoo model writes, under --out:
  <name>.inputs.bin / .json   the benchmark frame (frames.bench_inputs: the same frame
                              torch_bench.py uses), raw float32 in ONNX input order
  <name>.fp32.onnx            a copy of models/<name>.onnx
  <name>.qdq_<act>.onnx       the same graph with QuantizeLinear/DequantizeLinear around
                              every Conv (python3-onnx 1.12 has no onnxruntime.quantization,
                              so the insertion is done here):
      weights    int8, per output channel, symmetric (scale = max|w_c| / 127, zero point 0)
      bias       int32, scale = s_x * s_w[c], zero point 0 (what QLinearConv takes)
      activations per tensor, asymmetric (the min/max range, widened to include 0),
                 int8 (act s8) or uint8 (act u8); the Conv's input and its output are
                 each quantized and dequantized, so ORT's QDQ fusion turns each
                 DQ -> Conv -> Q into one QLinearConv and everything between the convs
                 (LeakyRelu, pooling, resize, concat, the in-graph pre/post-processing)
                 stays fp32.
      calibration min/max of every Conv's input and output over frames.calib_inputs
                 (fixture frames at 128x128), recorded with forward hooks on the torch
                 module that load_zoo rebuilds: ONNX Conv weights are named after the
                 torch modules ("enc.0.conv_x.weight" <-> module "enc.0.conv_x").
      A Conv that is no nn.Conv2d module (the denoisers' fixed box filter, F.conv2d
      on a buffer) has no calibration and stays fp32, as it does in torch_bench.py.
"""
import argparse
import json
import os
import shutil
import sys

import numpy as np
import onnx
import torch
from onnx import TensorProto, helper, numpy_helper

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import frames  # noqa: E402
from frames import Z  # noqa: E402


def calibrate(model, calib):
    ranges = {}
    hooks = []

    def hook(name):
        def f(mod, inp, out):
            for key, t in (("x", inp[0]), ("y", out)):
                lo, hi = float(t.min()), float(t.max())
                r = ranges.setdefault((name, key), [lo, hi])
                r[0], r[1] = min(r[0], lo), max(r[1], hi)
        return f

    for name, mod in model.named_modules():
        if isinstance(mod, torch.nn.Conv2d):
            hooks.append(mod.register_forward_hook(hook(name)))
    with torch.no_grad():
        for c in calib:
            model(*[torch.from_numpy(x) for x in c])
    for h in hooks:
        h.remove()
    return ranges


def act_qparams(lo, hi, act):
    lo, hi = min(lo, 0.0), max(hi, 0.0)
    qmin, qmax = (-128, 127) if act == "s8" else (0, 255)
    scale = max((hi - lo) / (qmax - qmin), 1e-8)
    zp = int(np.clip(round(qmin - lo / scale), qmin, qmax))
    return np.float32(scale), zp


def make_qdq(path, ranges, act, out_path):
    m = onnx.load(path)
    g = m.graph
    inits = {t.name: t for t in g.initializer}
    qtype, npq = (TensorProto.INT8, np.int8) if act == "s8" else (TensorProto.UINT8, np.uint8)
    new_nodes, new_inits, n_conv, n_fp32 = [], [], 0, 0
    for node in g.node:
        if node.op_type != "Conv":
            new_nodes.append(node)
            continue
        wname = node.input[1]
        mod = wname[: -len(".weight")] if wname.endswith(".weight") else None
        if wname not in inits or (mod, "x") not in ranges:
            # not a torch nn.Conv2d (e.g. the denoisers' fixed box filter, F.conv2d on a
            # buffer): no calibration from the hooks, so it stays fp32, as in torch_bench
            new_nodes.append(node)
            n_fp32 += 1
            continue
        p = f"{node.name or mod}_qdq"
        sx, zx = act_qparams(*ranges[(mod, "x")], act)
        sy, zy = act_qparams(*ranges[(mod, "y")], act)
        w = numpy_helper.to_array(inits[wname]).astype(np.float32)
        sw = np.maximum(np.abs(w).reshape(w.shape[0], -1).max(1) / 127.0, 1e-12).astype(np.float32)
        wq = np.clip(np.round(w / sw[:, None, None, None]), -127, 127).astype(np.int8)
        new_inits += [numpy_helper.from_array(np.array(sx, np.float32), p + ".x_scale"),
                      numpy_helper.from_array(np.array(zx, npq), p + ".x_zp"),
                      numpy_helper.from_array(np.array(sy, np.float32), p + ".y_scale"),
                      numpy_helper.from_array(np.array(zy, npq), p + ".y_zp"),
                      numpy_helper.from_array(wq, p + ".w_q"),
                      numpy_helper.from_array(sw, p + ".w_scale"),
                      numpy_helper.from_array(np.zeros(len(sw), np.int8), p + ".w_zp")]
        x, y = node.input[0], node.output[0]
        new_nodes += [
            helper.make_node("QuantizeLinear", [x, p + ".x_scale", p + ".x_zp"], [p + ".x_q"], p + "/Qx"),
            helper.make_node("DequantizeLinear", [p + ".x_q", p + ".x_scale", p + ".x_zp"], [p + ".x_dq"],
                             p + "/DQx"),
            helper.make_node("DequantizeLinear", [p + ".w_q", p + ".w_scale", p + ".w_zp"], [p + ".w_dq"],
                             p + "/DQw", axis=0),
        ]
        conv_in = [p + ".x_dq", p + ".w_dq"]
        if len(node.input) > 2 and node.input[2]:
            b = numpy_helper.to_array(inits[node.input[2]]).astype(np.float64)
            sb = (sx * sw).astype(np.float32)
            bq = np.round(b / sb.astype(np.float64)).astype(np.int32)
            new_inits += [numpy_helper.from_array(bq, p + ".b_q"), numpy_helper.from_array(sb, p + ".b_scale"),
                          numpy_helper.from_array(np.zeros(len(sb), np.int32), p + ".b_zp")]
            new_nodes.append(helper.make_node("DequantizeLinear", [p + ".b_q", p + ".b_scale", p + ".b_zp"],
                                              [p + ".b_dq"], p + "/DQb", axis=0))
            conv_in.append(p + ".b_dq")
        conv = helper.make_node("Conv", conv_in, [p + ".y"], node.name)
        conv.attribute.extend(node.attribute)
        new_nodes += [
            conv,
            helper.make_node("QuantizeLinear", [p + ".y", p + ".y_scale", p + ".y_zp"], [p + ".y_q"], p + "/Qy"),
            helper.make_node("DequantizeLinear", [p + ".y_q", p + ".y_scale", p + ".y_zp"], [y], p + "/DQy"),
        ]
        n_conv += 1
    used = {i for n in new_nodes for i in n.input}
    keep = [t for t in g.initializer if t.name in used]
    del g.node[:]
    g.node.extend(new_nodes)
    del g.initializer[:]
    g.initializer.extend(keep + new_inits)
    m.metadata_props.add(key="bench.qdq", value=f"{n_conv} Conv int8 (weights s8 per channel, activations "
                                                f"{act}), {n_fp32} Conv left fp32")
    onnx.checker.check_model(m)
    onnx.save(m, out_path)
    return n_conv, n_fp32


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--size", default="1280x720")
    ap.add_argument("--models", default="rdae8,rdae16,rdae32,unet16,deepfocus")
    ap.add_argument("--act", default="s8")
    ap.add_argument("--models-dir", default=Z.MODELS_DIR, help="where <name>.onnx/.pt are (bench/run.sh: a snapshot)")
    args = ap.parse_args()
    w, h = (int(v) for v in args.size.split("x"))
    os.makedirs(args.out, exist_ok=True)
    for name in args.models.split(","):
        src = os.path.join(args.models_dir, name + ".onnx")
        model = Z.load_zoo(name, path=os.path.join(args.models_dir, name + ".pt"))
        ins = frames.bench_inputs(name, h, w, model=model)
        names = frames.input_names(name)
        onnx_names = [i.name for i in onnx.load(src).graph.input]
        if names != onnx_names:
            raise ValueError(f"{name}: inputs {onnx_names}, frames.py gives {names}")
        meta, off = [], 0
        with open(os.path.join(args.out, name + ".inputs.bin"), "wb") as f:
            for n, x in zip(names, ins):
                x = np.ascontiguousarray(x, np.float32)
                f.write(x.tobytes())
                meta.append({"name": n, "dims": list(x.shape), "offset": off, "length": int(x.size)})
                off += int(x.size)
        with open(os.path.join(args.out, name + ".inputs.json"), "w") as f:
            json.dump({"model": name, "size": [w, h], "inputs": meta}, f)
        shutil.copyfile(src, os.path.join(args.out, name + ".fp32.onnx"))
        ranges = calibrate(model, frames.calib_inputs(name, model=model))
        for act in args.act.split(","):
            n, nf = make_qdq(src, ranges, act, os.path.join(args.out, f"{name}.qdq_{act}.onnx"))
            print(f"I,ort-prep,{name},qdq_{act},qdq,{n} Conv int8; {nf} Conv fp32 (not nn.Conv2d modules)")
            sys.stderr.write(f"ort_prep: {name}: qdq_{act}: {n} Conv int8, {nf} fp32; inputs "
                             f"{off * 4 / 2**20:.0f} MiB\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
