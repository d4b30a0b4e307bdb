#!/usr/bin/python3
"""A PNG strip of one frame: each EXR's color layer (or layer given as
FILE:LAYER), tone-mapped (x/(1+x))^(1/2.2) as the metrics are, side by side
with labels.  Usage: demo_strip.py OUT.png LABEL=FILE[:LAYER] ..."""
import os
import sys

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import OpenImageIO as oiio


def layer(path, name):
    inp = oiio.ImageInput.open(path)
    if inp is None:
        sys.exit(f"demo_strip: {path}: cannot open")
    spec = inp.spec()
    data = inp.read_image(format="float")
    inp.close()
    idx = [spec.channelnames.index(f"{name}.{c}") for c in "RGB"]
    return data[:, :, idx]


def main():
    out, items = sys.argv[1], sys.argv[2:]
    fig, axes = plt.subplots(1, len(items), figsize=(2.2 * len(items), 2.6))
    for ax, item in zip(np.atleast_1d(axes), items):
        label, spec = item.split("=", 1)
        path, _, name = spec.partition(":")
        img = np.maximum(layer(path, name or "color"), 0)
        ax.imshow(np.clip((img / (1 + img)) ** (1 / 2.2), 0, 1))
        ax.set_title(label, fontsize=8)
        ax.axis("off")
    fig.tight_layout()
    tmp = out + ".tmp.png"
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, out)


main()
