"""Dump every Conv of the zoo ONNX models with its shapes at a given frame size.

    /usr/bin/python3 bench/peers/conv_shapes.py [--height 720 --width 1280] [MODEL.onnx ...]

Default: every models/*.onnx.  The symbolic input dims (height, width, height/2, ...)
are bound to numbers, onnx.shape_inference fills in the rest, and for each Conv one
line is printed (whitespace separated, '#' lines are comments):

    model node cin cout kh kw sh sw ph pw group h_in w_in h_out w_out macs

pads are taken as symmetric (ph = pads[0], pw = pads[1]; a model with asymmetric pads
is refused).  macs = h_out * w_out * cout * (cin/group) * kh * kw.  bench/peers/xnn_conv
reads this file to time the layers one by one.
"""
import argparse
import glob
import os
import sys

import onnx
from onnx import shape_inference

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def bind_dim(param, h, w):
    """'height' -> h, 'width/4' -> w // 4, ..."""
    base, _, div = param.partition("/")
    v = {"height": h, "width": w}.get(base)
    if v is None:
        raise ValueError(f"unknown symbolic dim {param!r}")
    return v // int(div) if div else v


def conv_layers(path, h, w):
    m = onnx.load(path)
    for vi in m.graph.input:
        for d in vi.type.tensor_type.shape.dim:
            if d.dim_param:
                d.dim_value = bind_dim(d.dim_param, h, w)   # clears dim_param (oneof)
    # drop stale value_info / outputs shapes with symbolic dims, re-infer everything
    del m.graph.value_info[:]
    for vo in m.graph.output:
        vo.type.tensor_type.ClearField("shape")
    m = shape_inference.infer_shapes(m, strict_mode=True, data_prop=True)
    shapes = {}
    for vi in list(m.graph.value_info) + list(m.graph.input) + list(m.graph.output):
        dims = [d.dim_value if d.HasField("dim_value") else None for d in vi.type.tensor_type.shape.dim]
        shapes[vi.name] = dims
    inits = {t.name: list(t.dims) for t in m.graph.initializer}
    name = os.path.splitext(os.path.basename(path))[0]
    rows = []
    for k, node in enumerate(m.graph.node):
        if node.op_type != "Conv":
            continue
        a = {x.name: onnx.helper.get_attribute_value(x) for x in node.attribute}
        wshape = inits[node.input[1]]
        cout, cin_g, kh, kw = wshape
        g = a.get("group", 1)
        pads = a.get("pads", [0, 0, 0, 0])
        if pads[0] != pads[2] or pads[1] != pads[3]:
            raise ValueError(f"{path}: {node.name}: asymmetric pads {pads}")
        sh, sw = a.get("strides", [1, 1])
        if a.get("dilations", [1, 1]) != [1, 1]:
            raise ValueError(f"{path}: {node.name}: dilated Conv")
        xin, yout = shapes.get(node.input[0]), shapes.get(node.output[0])
        if not xin or not yout or None in xin or None in yout:
            raise ValueError(f"{path}: {node.name}: shape inference left {xin} -> {yout}")
        rows.append((name, node.name or f"conv{k}", cin_g * g, cout, kh, kw, sh, sw, pads[0], pads[1], g,
                     xin[2], xin[3], yout[2], yout[3], yout[2] * yout[3] * cout * cin_g * kh * kw))
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--height", type=int, default=720)
    ap.add_argument("--width", type=int, default=1280)
    ap.add_argument("models", nargs="*")
    args = ap.parse_args()
    paths = args.models or sorted(glob.glob(os.path.join(ROOT, "models", "*.onnx")))
    print(f"# conv layers at {args.width}x{args.height}: model node cin cout kh kw sh sw ph pw group "
          "h_in w_in h_out w_out macs")
    for p in paths:
        rows = conv_layers(p, args.height, args.width)
        total = sum(r[-1] for r in rows)
        print(f"# {rows[0][0]}: {len(rows)} Conv, {total / 1e9:.3f} GMAC per frame")
        for r in rows:
            print(" ".join(str(x) for x in r))
    return 0


if __name__ == "__main__":
    sys.exit(main())
