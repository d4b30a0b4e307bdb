"""Quality metrics, defined exactly as host_tools/metrics.h defines them, so
the zoo's numbers and Fovea's numbers mean the same thing.

Images are float arrays [3, H, W] of linear HDR radiance.
  rmse      raw linear values
  psnr      on tm(x) = (x'/(1+x'))^(1/2.2), x' = max(x, 0); peak 1
  ssim      on tm, 11x11 Gaussian (sigma 1.5), K1 .01, K2 .03, L 1, 'valid'
  temporal  mean |(o_t - o_{t-1}) - (r_t - r_{t-1})| on tm
"""
import numpy as np


def tonemap(x):
    x = np.maximum(np.asarray(x, np.float64), 0.0)
    with np.errstate(invalid="ignore"):
        y = np.where(np.isinf(x), 1.0, x / (1.0 + x))
    return y ** (1.0 / 2.2)


def rmse(a, b):
    return float(np.sqrt(np.mean((np.asarray(a, np.float64) - np.asarray(b, np.float64)) ** 2)))


def psnr(a, b):
    mse = float(np.mean((tonemap(a) - tonemap(b)) ** 2))
    return float("inf") if mse == 0 else 10.0 * np.log10(1.0 / mse)


def _gauss_window(n=11, sigma=1.5):
    x = np.arange(n) - (n - 1) / 2.0
    g = np.exp(-x * x / (2 * sigma * sigma))
    return g / g.sum()


def _filt_valid(img, g):
    n = g.size
    h, w = img.shape
    t = sum(g[i] * img[i:h - n + 1 + i, :] for i in range(n))
    return sum(g[j] * t[:, j:w - n + 1 + j] for j in range(n))


def ssim(a, b):
    ta, tb = tonemap(a), tonemap(b)
    g = _gauss_window()
    c1, c2 = 0.01 ** 2, 0.03 ** 2
    vals = []
    for k in range(3):
        x, y = ta[k], tb[k]
        mx, my = _filt_valid(x, g), _filt_valid(y, g)
        sxx = _filt_valid(x * x, g) - mx * mx
        syy = _filt_valid(y * y, g) - my * my
        sxy = _filt_valid(x * y, g) - mx * my
        m = ((2 * mx * my + c1) * (2 * sxy + c2)) / ((mx * mx + my * my + c1) * (sxx + syy + c2))
        vals.append(m.mean())
    return float(np.mean(vals))


def temporal(out_prev, out, ref_prev, ref):
    d = (tonemap(out) - tonemap(out_prev)) - (tonemap(ref) - tonemap(ref_prev))
    return float(np.mean(np.abs(d)))


def sequence_metrics(outs, refs):
    """outs, refs: [T, 3, H, W].  Per-frame rmse/psnr/ssim and the temporal
    error of frames 1..T-1, plus summaries: final frame, and means."""
    T = len(outs)
    per = [dict(rmse=rmse(outs[t], refs[t]), psnr=psnr(outs[t], refs[t]), ssim=ssim(outs[t], refs[t]))
           for t in range(T)]
    for t in range(1, T):
        per[t]["temporal"] = temporal(outs[t - 1], outs[t], refs[t - 1], refs[t])
    return dict(per_frame=per,
                final=per[-1],
                mean_psnr=float(np.mean([p["psnr"] for p in per])),
                mean_rmse=float(np.mean([p["rmse"] for p in per])),
                mean_temporal=float(np.mean([p["temporal"] for p in per[1:]])) if T > 1 else 0.0)
