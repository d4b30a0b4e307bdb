"""Independent float64 numpy/scipy reference for host_tools/metrics.c, used by
tests/host/test_metrics.c.  Run with Debian's /usr/bin/python3 (numpy, scipy).

  metrics_ref.py W H A B [A_PREV B_PREV]

Each file is raw little-endian float32, three planes R, G, B of H*W values.
Prints "rmse psnr ssim [temporal]" with 17 significant digits.  The SSIM here
is a direct 2-D correlation with the full 11x11 window (not separable) cropped
to the valid region, so it checks the C code's separable ring-buffer version
rather than repeating it."""
import sys

import numpy as np
from scipy import ndimage


def load(path, w, h):
    return np.fromfile(path, dtype="<f4").reshape(3, h, w).astype(np.float64)


def tonemap(x):
    x = np.where(np.isnan(x), x, np.maximum(x, 0.0))
    with np.errstate(invalid="ignore"):
        t = np.where(np.isinf(x), 1.0, x / (1.0 + x))
    return t ** (1.0 / 2.2)


def ssim(a, b):
    r = np.arange(11) - 5.0
    g = np.exp(-r * r / (2 * 1.5 ** 2))
    win = np.outer(g, g)
    win /= win.sum()
    c1, c2 = (0.01 * 1.0) ** 2, (0.03 * 1.0) ** 2
    means = []
    for k in range(3):
        x, y = a[k], b[k]
        f = lambda z: ndimage.correlate(z, win, mode="constant")[5:-5, 5:-5]
        mx, my = f(x), f(y)
        vx, vy, cxy = f(x * x) - mx * mx, f(y * y) - my * my, f(x * y) - mx * my
        s = ((2 * mx * my + c1) * (2 * cxy + c2)) / ((mx * mx + my * my + c1) * (vx + vy + c2))
        means.append(s.mean())
    return float(np.mean(means))


def main():
    w, h = int(sys.argv[1]), int(sys.argv[2])
    a, b = load(sys.argv[3], w, h), load(sys.argv[4], w, h)
    rmse = float(np.sqrt(np.mean((a - b) ** 2)))
    ta, tb = tonemap(a), tonemap(b)
    mse = float(np.mean((ta - tb) ** 2))
    psnr = float("inf") if mse == 0 else -10.0 * np.log10(mse)
    vals = [rmse, psnr, ssim(ta, tb)]
    if len(sys.argv) > 6:
        ap, bp = tonemap(load(sys.argv[5], w, h)), tonemap(load(sys.argv[6], w, h))
        vals.append(float(np.mean(np.abs((ta - ap) - (tb - bp)))))
    print(" ".join("%.17g" % v for v in vals))


if __name__ == "__main__":
    main()
