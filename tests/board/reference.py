"""Independent numpy reference for the emulated board's outputs.

Decodes the raw frames fovea-board dumped (capture.txt + raw_NNNN.npy) with
the colour maths written out in docs/target.md, in float64 and with numpy's own
indexing (no code shared with frame_convert.c), applies the toy model (BT.601
luma, 3x3 box, clamp-to-edge), and compares with the board's out_NNNN_*.npy.
float64 against float32 differs by rounding only: the bound is 1e-5.
  /usr/bin/python3 tests/board/reference.py DUMP_DIR
Prints one line and exits non-zero on a mismatch."""
import glob
import os
import sys

import numpy as np

KR_KB = {"601": (0.299, 0.114), "709": (0.2126, 0.0722)}


def read_desc(d):
    desc = {}
    for line in open(os.path.join(d, "capture.txt")):
        k, v = line.split()
        desc[k] = v
    return desc


def decode(raw, desc, H, W):
    fmt, w, h, stride = desc["format"], int(desc["width"]), int(desc["height"]), int(desc["stride"])
    ys = (2 * np.arange(H) + 1) * h // (2 * H)  # nearest pixel centre
    xs = (2 * np.arange(W) + 1) * w // (2 * W)
    yy, xx = np.meshgrid(ys, xs, indexing="ij")
    if fmt == "RGB24":
        rows = raw[: stride * h].reshape(h, stride)
        rgb = np.stack([rows[yy, 3 * xx + c] for c in range(3)]).astype(np.float64) / 255.0
        return np.clip(rgb, 0, 1)
    if fmt in ("YUYV", "UYVY"):
        rows = raw[: stride * h].reshape(h, stride)
        base = (xx // 2) * 4
        if fmt == "YUYV":
            Y, Cb, Cr = rows[yy, base + (xx % 2) * 2], rows[yy, base + 1], rows[yy, base + 3]
        else:
            Y, Cb, Cr = rows[yy, base + 1 + (xx % 2) * 2], rows[yy, base], rows[yy, base + 2]
    elif fmt == "NV12":
        luma = raw[: stride * h].reshape(h, stride)
        ch = raw[stride * h: stride * h + stride * ((h + 1) // 2)].reshape((h + 1) // 2, stride)
        Y, Cb, Cr = luma[yy, xx], ch[yy // 2, (xx // 2) * 2], ch[yy // 2, (xx // 2) * 2 + 1]
    else:
        raise SystemExit("reference: unknown format " + fmt)
    kr, kb = KR_KB[desc.get("matrix", "601")]
    kg = 1 - kr - kb
    if desc.get("range", "limited") == "full":
        yf, pb, pr = Y / 255.0, (Cb - 128.0) / 255.0, (Cr - 128.0) / 255.0
    else:
        yf, pb, pr = (Y - 16.0) / 219.0, (Cb - 128.0) / 224.0, (Cr - 128.0) / 224.0
    r = yf + 2 * (1 - kr) * pr
    g = yf - 2 * kb * (1 - kb) / kg * pb - 2 * kr * (1 - kr) / kg * pr
    b = yf + 2 * (1 - kb) * pb
    return np.clip(np.stack([r, g, b]), 0, 1)


def toy_model(rgb):
    luma = 0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2]
    p = np.pad(luma, 1, mode="edge")
    H, W = luma.shape
    return sum(p[dy:dy + H, dx:dx + W] for dy in range(3) for dx in range(3)) / 9.0


def main():
    d = sys.argv[1]
    desc = read_desc(d)
    worst, n = 0.0, 0
    for raw_path in sorted(glob.glob(os.path.join(d, "raw_*.npy"))):
        idx = os.path.basename(raw_path)[4:8]
        out = np.load(glob.glob(os.path.join(d, "out_%s_*.npy" % idx))[0])
        H, W = out.shape[2], out.shape[3]
        ref = toy_model(decode(np.load(raw_path), desc, H, W))
        worst = max(worst, float(np.abs(out[0, 0].astype(np.float64) - ref).max()))
        n += 1
    ok = n > 0 and worst < 1e-5
    print("reference %s: %d frames (%s %sx%s), max abs error %.3g %s" % (
        d, n, desc["format"], desc["width"], desc["height"], worst, "ok" if ok else "MISMATCH"))
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
