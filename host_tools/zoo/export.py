"""Export zoo models to ONNX (opset 13) with Fovea's metadata.

  /usr/bin/python3 host_tools/zoo/export.py                 # every zoo model, untrained
                                                            # unless models/<name>.pt exists
  /usr/bin/python3 host_tools/zoo/export.py rdae16 --init   # re-initialise (seeded) and export
  /usr/bin/python3 host_tools/zoo/export.py --check         # only re-check the .onnx files
                                                            # (structure, and outputs vs the .pt)

  /usr/bin/python3 host_tools/zoo/export.py kpcn16 --init --dir /work/data/zoo_smoke
                                                            # a staged model, outside models/

Writes models/<name>.onnx and models/<name>.pt (or under --dir); checks the
graph with onnx.checker, that only supported ops appear (Fovea's own domain:
ai.fovea.KernelApply only), and the symbolic dims.
"""
import argparse
import os
import sys
import warnings

import onnx
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import models as Z  # noqa: E402
from kernel_apply import CUSTOM_OPSETS, DOMAIN  # noqa: E402

SUPPORTED_OPS = {
    "Conv", "Relu", "LeakyRelu", "Elu", "Tanh", "Sigmoid", "Clip", "MaxPool", "AveragePool",
    "Resize", "Concat", "Add", "Sub", "Mul", "Div", "Log", "Exp", "Pow", "Max", "Min",
    "SpaceToDepth", "DepthToSpace", "Slice", "Pad", "Identity", "Reshape", "Transpose",
    "Constant", "Cast", "Shape", "Gather", "Unsqueeze", "Softmax",
}
SUPPORTED_CUSTOM_OPS = {(DOMAIN, "KernelApply")}

DENOISE_BINDS = {
    "color": "color.R,color.G,color.B",
    "albedo": "albedo.R,albedo.G,albedo.B",
    "normal": "normal.X,normal.Y,normal.Z",
    "depth": "depth.Z",
    "roughness": "roughness.Y",
    "color_out": "color.R,color.G,color.B",
}
DEEPFOCUS_BINDS = {
    "color": "color.R,color.G,color.B",
    "depth": "depth.Z",
    "focus": "@fovea.focus_distance",
    "aperture": "@fovea.aperture_radius",
    "focal_px": "@fovea.focal_px",   # or width * focal_length_mm / sensor_width_mm
    "color_out": "color.R,color.G,color.B",
}

MULTIFOCAL_BINDS = {
    "color": "color.R,color.G,color.B",
    "depth": "depth.Z",
    "aperture": "@fovea.aperture_radius",
    "focal_px": "@fovea.focal_px",
}

LIGHTFIELD_BINDS = {
    "color": "color.R,color.G,color.B",
    "depth": "depth.Z",
    "eyebox": "@fovea.eyebox_m",
    "focal_px": "@fovea.focal_px",
}


def view_meta(model):
    """The light-field outputs: one per view, bound to the layer v<ii>_<jj>
    (the references' file names, docs/frame-format.md), so `fovea run`
    writes them into one EXR, with fovea.view_count in its header (and the
    input's eye box and focal length)."""
    meta = {f"fovea.bind.{v}": ",".join(f"{v}.{c}" for c in "RGB") for v in model.view_names}
    meta.update({"fovea.view_count": str(model.views), "fovea.output_attrs": "fovea.view_count"})
    return meta


def plane_meta(model):
    """The plane file's header (docs/frame-format.md), recorded in the model's
    metadata; fovea.output_attrs makes `fovea run` write it into each output
    frame with the input frame's fovea.* attributes (docs/model-format.md)."""
    m = model.num_planes
    meta = {"fovea.bind.planes": ",".join(f"plane{k}.{c}" for k in range(m) for c in "RGB"),
            "fovea.plane_count": str(m)}
    for k, (dist, dia) in enumerate(zip(model.distances, model.diopters)):
        meta[f"fovea.plane_distance_{k}"] = repr(dist)
        meta[f"fovea.plane_diopter_{k}"] = repr(dia)
    meta["fovea.output_attrs"] = ",".join(k for k in meta if k != "fovea.bind.planes")
    return meta


def hw_axes(k):
    if k == 1:
        return {2: "height", 3: "width"}
    return {2: f"height/{k}", 3: f"width/{k}"}


def io_spec(model):
    """(input names, output names, dynamic_axes, metadata) for a zoo module."""
    if isinstance(model, Z.DeepFocus):
        ins = ["color", "depth", "focus", "aperture", "focal_px"]
        outs = ["color_out"]
        dyn = {"color": hw_axes(1), "depth": hw_axes(1), "color_out": hw_axes(1)}
        meta = {f"fovea.bind.{k}": v for k, v in DEEPFOCUS_BINDS.items()}
        meta["fovea.size_multiple"] = "2"
        meta["fovea.family"] = "deepfocus"
        return ins, outs, dyn, meta
    if isinstance(model, Z.Multifocal):
        ins = ["color", "depth", "aperture", "focal_px"]
        outs = ["planes"]
        dyn = {"color": hw_axes(1), "depth": hw_axes(1), "planes": hw_axes(1)}
        meta = {f"fovea.bind.{k}": v for k, v in MULTIFOCAL_BINDS.items()}
        meta.update(plane_meta(model))
        meta["fovea.size_multiple"] = "2"
        meta["fovea.family"] = "multifocal"
        return ins, outs, dyn, meta
    if isinstance(model, Z.LightField):
        ins = ["color", "depth", "eyebox", "focal_px"]
        outs = list(model.view_names)
        dyn = {n: hw_axes(1) for n in ["color", "depth"] + outs}
        meta = {f"fovea.bind.{k}": v for k, v in LIGHTFIELD_BINDS.items()}
        meta.update(view_meta(model))
        meta["fovea.size_multiple"] = "2"
        meta["fovea.family"] = "lightfield"
        return ins, outs, dyn, meta
    ins = ["color", "albedo", "normal", "depth", "roughness"]
    outs = ["color_out"]
    dyn = {n: hw_axes(1) for n in ins + outs}
    pairs = []
    for i in range(model.num_states):
        si, so = f"state_in.{i}", f"state_out.{i}"
        ins.append(si)
        outs.append(so)
        dyn[si] = hw_axes(2 ** i)
        dyn[so] = hw_axes(2 ** i)
        pairs.append(f"{si}:{so}")
    meta = {f"fovea.bind.{k}": v for k, v in DENOISE_BINDS.items()}
    if pairs:
        meta["fovea.state"] = ",".join(pairs)
    meta["fovea.size_multiple"] = str(2 ** model.levels)
    meta["fovea.family"] = "kpcn" if isinstance(model, Z.KernelDenoise) else "rdae" if model.recurrent else "unet"
    return ins, outs, dyn, meta


def export(model, path, name, extra_meta=None, h=64, w=96):
    model = model.eval()
    ins, outs, dyn, meta = io_spec(model)
    if extra_meta:
        meta.update(extra_meta)
    meta["fovea.zoo_name"] = name
    args = Z.example_inputs(model, h, w)
    tmp = path + ".tmp"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(model, args, tmp, opset_version=13, do_constant_folding=True,
                          input_names=ins, output_names=outs, dynamic_axes=dyn,
                          custom_opsets=CUSTOM_OPSETS if isinstance(model, Z.KernelDenoise) else None)
    m = onnx.load(tmp)
    fix_static_dims(m, model, args)
    del m.metadata_props[:]
    for k, v in meta.items():
        p = m.metadata_props.add()
        p.key, p.value = k, v
    m.producer_name = "fovea-zoo"
    onnx.save(m, tmp)
    check(tmp)
    os.replace(tmp, path)
    return m


def fix_static_dims(m, model, args):
    """Batch and channel dims of the graph outputs as torch makes them: the
    exporter names them (e.g. 'Mulcolor_out_dim_0') where a custom-domain node
    (KernelApply) lies on the path, though they are fixed."""
    with torch.no_grad():
        ref = model(*args)
    ref = ref if isinstance(ref, tuple) else (ref,)
    for vi, r in zip(m.graph.output, ref):
        for i, d in enumerate(vi.type.tensor_type.shape.dim[:2]):
            if d.dim_param:
                d.dim_value = int(r.shape[i])


def check(path):
    """onnx.checker, the op set, dims named height/width[/K], metadata present."""
    m = onnx.load(path)
    onnx.checker.check_model(m)
    ops = {n.op_type for n in m.graph.node if not n.domain}
    custom = {(n.domain, n.op_type) for n in m.graph.node if n.domain}
    bad = (ops - SUPPORTED_OPS) | {f"{d}.{o}" for d, o in custom - SUPPORTED_CUSTOM_OPS}
    if bad:
        raise SystemExit(f"{path}: unsupported ops {sorted(bad)}")
    for n in m.graph.node:
        if n.op_type == "Conv":
            g = [a.i for a in n.attribute if a.name == "group"]
            if g and g[0] != 1:
                raise SystemExit(f"{path}: grouped Conv {n.name}")
        if n.op_type == "Resize":
            mode = [a.s.decode() for a in n.attribute if a.name == "mode"]
            if mode and mode[0] not in ("nearest", "linear"):
                raise SystemExit(f"{path}: Resize mode {mode}")
    meta = {p.key: p.value for p in m.metadata_props}
    for vi in list(m.graph.input) + list(m.graph.output):
        dims = vi.type.tensor_type.shape.dim
        desc = [d.dim_param or d.dim_value for d in dims]
        if desc[0] != 1:
            raise SystemExit(f"{path}: {vi.name} batch {desc[0]}")
        for d in desc[2:]:
            if isinstance(d, str) and not (d in ("height", "width") or
                                           d.split("/")[0] in ("height", "width")):
                raise SystemExit(f"{path}: {vi.name} has dim {d!r}")
    for vi in m.graph.input:
        if vi.name.startswith("state_in."):
            continue
        if f"fovea.bind.{vi.name}" not in meta:
            raise SystemExit(f"{path}: input {vi.name} not bound")
    return m, sorted(ops | {f"{d}.{o}" for d, o in custom}), meta


def verify(model, path, sizes=((32, 48), (48, 32)), tol=1e-4):
    """Runs the ONNX file with the numpy interpreter (onnx_ref.py) and the
    torch module on the same seeded inputs; returns the worst relative error."""
    import numpy as np
    import onnx_ref
    m = onnx.load(path)
    names = [i.name for i in m.graph.input]
    worst = 0.0
    for h, w in sizes:
        ins = Z.example_inputs(model, h, w, seed=3)
        with torch.no_grad():
            ref = model(*ins)
        ref = ref if isinstance(ref, tuple) else (ref,)
        out = onnx_ref.run(m, {n: v.numpy() for n, v in zip(names, ins)})
        for (k, o), r in zip(out.items(), ref):
            r = r.numpy()
            e = float(np.abs(o - r).max() / (np.abs(r).max() + 1e-12))
            worst = max(worst, e)
    if worst > tol:
        raise SystemExit(f"{path}: ONNX and torch differ (max rel err {worst:.2e})")
    return worst


def describe(path):
    m, ops, meta = check(path)
    def sig(vi):
        d = [x.dim_param or x.dim_value for x in vi.type.tensor_type.shape.dim]
        return f"{vi.name}[{','.join(map(str, d))}]"
    print(f"{path}: {len(m.graph.node)} nodes, ops {' '.join(ops)}")
    print("  in : " + " ".join(sig(v) for v in m.graph.input))
    print("  out: " + " ".join(sig(v) for v in m.graph.output))
    for k, v in meta.items():
        print(f"  {k} = {v}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("names", nargs="*", default=list(Z.SHIPPED))
    ap.add_argument("--init", action="store_true", help="ignore models/<name>.pt, init with seed")
    ap.add_argument("--check", action="store_true")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--dir", default=Z.MODELS_DIR, help="where <name>.onnx/.pt are (default models/)")
    a = ap.parse_args()
    torch.set_num_threads(1)
    os.makedirs(a.dir, exist_ok=True)
    for name in a.names:
        onnx_path = os.path.join(a.dir, name + ".onnx")
        pt_path = os.path.join(a.dir, name + ".pt")
        if a.check:
            describe(onnx_path)
            print(f"  onnx_ref vs torch ({pt_path}): max rel err "
                  f"{verify(Z.load_zoo(name, pt_path), onnx_path):.1e}")
            continue
        extra = {}
        if os.path.exists(pt_path) and not a.init:
            model = Z.load_zoo(name, pt_path)
            blob = torch.load(pt_path, map_location="cpu")
            extra = {"fovea.zoo_trained": str(blob.get("trained", "no"))}
        else:
            torch.manual_seed(a.seed)
            model = Z.build_zoo(name).eval()
            Z.save_zoo(name, model, path=pt_path, extra={"trained": "no"})
            extra = {"fovea.zoo_trained": "no"}
        export(model, onnx_path, name, extra)
        describe(onnx_path)
        print(f"  onnx_ref vs torch: max rel err {verify(model, onnx_path):.1e}")


if __name__ == "__main__":
    main()
