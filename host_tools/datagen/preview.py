"""Contact sheet of Fovea frame EXRs, for eyeballing the data.

  /usr/bin/python3 host_tools/datagen/preview.py OUT.png FRAME.exr [FRAME.exr ...]

One row per file: every layer present among color, reference, albedo, normal,
depth, roughness (and color_out), tone-mapped (x/(1+x), sRGB-ish gamma).
"""
import sys

import numpy as np
import OpenImageIO as oiio

LAYERS = [("color", "RGB"), ("color_out", "RGB"), ("reference", "RGB"), ("albedo", "RGB"),
          ("normal", "XYZ"), ("depth", "Z"), ("roughness", "Y")]


def read_exr(path):
    """Returns ({channel name: [H,W] float32}, {float attribute: value})."""
    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise RuntimeError(f"{path}: {oiio.geterror()}")
    spec = inp.spec()
    px = inp.read_image(format="float")
    inp.close()
    chans = {n: px[:, :, i].copy() for i, n in enumerate(spec.channelnames)}
    attrs = {}
    for p in spec.extra_attribs:
        if p.type in (oiio.TypeFloat, "double") or str(p.type) in ("float", "double"):
            attrs[p.name] = float(p.value)
    return chans, attrs


def layer(chans, name, comps):
    keys = [f"{name}.{c}" for c in comps]
    if not all(k in chans for k in keys):
        return None
    return np.stack([chans[k] for k in keys], -1)


def tone(img, name):
    if name == "normal":
        return img * 0.5 + 0.5
    if name == "depth":
        d = 1.0 / (1.0 + img)
        d = (d - d.min()) / max(d.max() - d.min(), 1e-6)
        return np.repeat(d, 3, -1)
    if name == "roughness":
        return np.repeat(img, 3, -1)
    x = np.maximum(img, 0)
    return (x / (1 + x)) ** (1 / 2.2)


def main():
    out, files = sys.argv[1], sys.argv[2:]
    rows = []
    for f in files:
        chans, _ = read_exr(f)
        tiles = []
        for name, comps in LAYERS:
            img = layer(chans, name, comps)
            if img is not None:
                tiles.append(np.clip(tone(img, name), 0, 1))
        rows.append(np.concatenate(tiles, 1))
    wmax = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 0), (0, wmax - r.shape[1]), (0, 0))) for r in rows]
    sheet = np.concatenate(rows, 0).astype(np.float32)
    o = oiio.ImageOutput.create(out)
    spec = oiio.ImageSpec(sheet.shape[1], sheet.shape[0], 3, oiio.UINT8)
    o.open(out, spec)
    o.write_image(sheet)
    o.close()


if __name__ == "__main__":
    main()
