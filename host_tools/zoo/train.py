"""Train zoo models on CPU and export them.

  /usr/bin/python3 host_tools/zoo/train.py rdae16 --minutes 10 [--data data/train]
  /usr/bin/python3 host_tools/zoo/train.py deepfocus --minutes 8 [--data data/focus_train]
  /usr/bin/python3 host_tools/zoo/train.py multifocal --minutes 3 [--data data/stack_train] [--resume]
  /usr/bin/python3 host_tools/zoo/train.py lightfield --minutes 4 [--data data/lf_train] [--resume]

Denoisers (rdae*, unet*): 7-frame windows of the 8-frame sequences, random
crops, flips/transposes (normals adjusted), sequences played backwards with
probability 1/2, and extra camera freezes (a frame repeated) with
probability 0.1 per frame.  Loss per frame, in log1p space:
  0.8 * L1(out, ref) + 0.1 * L1(LoG(out), LoG(ref)) + 0.1 * L1(d/dt out, d/dt ref)
with LoG a 9x9 Laplacian of Gaussian (sigma 1.5) and d/dt the frame difference,
weighted over the 7 frames by [0.011, 0.044, 0.135, 0.325, 0.607, 0.882, 1.0]
(later frames count more).  Recurrent states start at zero.

DeepFocus: random crops of the views (--crop 128 = whole 128x128 views); loss
L1 + 0.5 * L1 of x/y gradients in log1p space, leaving out an 8 px band along
crop edges that lie inside the frame (the blur there depends on pixels outside
the crop); real frame borders stay in the loss.

Multifocal (models.Multifocal), supervised through the retinal model
(retinal.py, the arithmetic of `fovea retinal`) against focal stacks
(data/stack_train/stack_<seed>_f<kk>.exr, docs/dataset.md): per item a random
crop of one stack (--crop, even offsets, flips/transposes, exposure jitter)
and --accommodations of its K references at random; the M planes the model
makes are blurred and summed as an eye focused at each of those distances
sees them, and the loss is focus_loss of that retinal image against the
thin-lens reference, masked as for DeepFocus but with a band as wide as the
largest blur of the stack (stack_band: at least 8 px, at most a quarter of
the crop).  Validation (default tests/data/display): the mean tone-mapped
PSNR of the retinal image over every accommodation of every stack, beside the
linear depth blend's (`fovea baseline multifocal-linear`).

Light field (models.LightField) against rendered light fields
(data/lf_train/lf_<seed>_center.exr and _v<ii>_<jj>.exr, docs/dataset.md),
whose grid must be the model's N x N: per item a random crop of one light
field (--crop, even offsets) with flips and transposes that also remap the
view grid (a horizontal flip swaps columns j and N-1-j, a vertical one rows,
a transpose (i, j) and (j, i)) and exposure jitter; the loss is focus_loss
of every view but the centre (the input itself) against its render, masked
along crop edges inside the frame by the largest shift plus 8 px
(lf_band).  Validation (default tests/data/display): per light field the
tone-mapped PSNR of every off-centre view, their mean and the worst, beside
the centre view unwarped and `fovea baseline lightfield-dibr` (run through
build/host/fovea when it is built).

Adam (lr 1e-3 -> cosine to 5e-5, betas 0.9/0.99), time-budgeted: it trains for
--minutes of wall time, then saves models/<name>.pt and exports
models/<name>.onnx (export.py, with the onnx_ref check).  The log goes to
stdout; pass --log to also write a JSON history.

Checkpoints: every --ckpt-minutes (and at the end) the model, the optimizer,
the step, the elapsed training time, the samplers' random state and the
history go to --checkpoint (default data/checkpoints/<name>.ckpt), written
atomically, and the --log history with it.  --resume continues from that
checkpoint when it exists: the same schedule over the same total --minutes,
counting the time already trained; without one it starts from the weights in
<out-dir>/<name>.pt (default models/) with a fresh optimizer, or fresh weights
when there is none.  --rescan-minutes adds denoising sequences that finished
under --data since the start (a background render).

kpcn* (models.KernelDenoise) trains as the other denoisers: the same windows,
loss and schedule; only its output layer differs.
"""
import argparse
import json
import math
import os
import random
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import data as D  # noqa: E402
import export as E  # noqa: E402
import models as Z  # noqa: E402
import retinal as R  # noqa: E402
sys.path.insert(0, os.path.dirname(HERE))
from progress import Progress  # noqa: E402  host_tools/progress.py: a bar on a terminal only

FRAME_WEIGHTS = [0.011, 0.044, 0.135, 0.325, 0.607, 0.882, 1.0]


def log_kernel(n=9, sigma=1.5):
    x = torch.arange(n, dtype=torch.float32) - (n - 1) / 2
    yy, xx = torch.meshgrid(x, x, indexing="ij")
    r2 = xx ** 2 + yy ** 2
    k = (r2 - 2 * sigma ** 2) / sigma ** 4 * torch.exp(-r2 / (2 * sigma ** 2))
    k = k - k.mean()
    return (k / k.abs().sum()).view(1, 1, n, n)


LOG_K = log_kernel()


def laplacian(x):
    n, c, h, w = x.shape
    y = F.conv2d(x.reshape(n * c, 1, h, w), LOG_K, padding=LOG_K.shape[-1] // 2)
    return y.view(n, c, h, w)


def tlog(x):
    return torch.log1p(torch.clamp(x, min=0))


# --- denoiser data ---------------------------------------------------------------

class SequenceSampler:
    """Random training windows from a list of sequence dicts (numpy [T,C,H,W])."""

    def __init__(self, seqs, frames=7, crop=64, freeze_prob=0.1, seed=0):
        self.seqs, self.frames, self.crop, self.freeze = seqs, frames, crop, freeze_prob
        self.rng = random.Random(seed)

    def one(self):
        r = self.rng
        s = self.seqs[r.randrange(len(self.seqs))]
        T, _, H, W = s["color"].shape
        t0 = r.randrange(T - self.frames + 1)
        idx = list(range(t0, t0 + self.frames))
        if r.random() < 0.5:
            idx = idx[::-1]                               # play backwards
        for k in range(1, len(idx)):                      # extra camera freezes
            if r.random() < self.freeze:
                idx[k] = idx[k - 1]
        c = self.crop
        y, x = r.randrange(H - c + 1), r.randrange(W - c + 1)
        out = {k: v[idx, :, y:y + c, x:x + c].copy() for k, v in s.items()}
        if r.random() < 0.5:                              # horizontal flip: normal.X -> -X
            out = {k: v[..., ::-1] for k, v in out.items()}
            out["normal"][:, 0] *= -1
        if r.random() < 0.5:                              # vertical flip: normal.Y -> -Y
            out = {k: v[..., ::-1, :] for k, v in out.items()}
            out["normal"][:, 1] *= -1
        if r.random() < 0.5:                              # transpose: swap X and Y
            out = {k: np.swapaxes(v, -1, -2) for k, v in out.items()}
            out["normal"] = out["normal"][:, [1, 0, 2]]
        if r.random() < 0.3:                              # exposure jitter (linear, so exact)
            e = math.exp(r.uniform(-1.0, 1.0))
            out["color"] = out["color"] * e
            out["reference"] = out["reference"] * e
        return {k: np.ascontiguousarray(v) for k, v in out.items()}

    def batch(self, n):
        items = [self.one() for _ in range(n)]
        # -> dict of [T, N, C, h, w] tensors
        return {k: torch.from_numpy(np.stack([it[k] for it in items], 1)) for k in items[0]}


def run_sequence(model, b, multiple=16):
    """b: dict of [T,N,C,H,W]; returns outputs [T,N,3,H,W].  A frame whose sides
    are not multiples of `multiple` (the zoo denoisers' 4 poolings) is padded on
    the right and bottom by edge replication and the output cropped back, as
    the C pipeline does (docs/frame-format.md, "Frames of any size")."""
    T, N, _, H, W = b["color"].shape
    ph, pw = -H % multiple, -W % multiple
    pad = (lambda x: F.pad(x, (0, pw, 0, ph), mode="replicate")) if ph or pw else (lambda x: x)
    states = model.zero_states(N, H + ph, W + pw)
    outs = []
    for t in range(T):
        o = model(*(pad(b[k][t]) for k in ("color", "albedo", "normal", "depth", "roughness")), *states)
        outs.append(o[0][..., :H, :W])
        states = list(o[1:])
    return torch.stack(outs, 0)


def denoise_loss(out, ref, weights):
    lo, lr = tlog(out), tlog(ref)
    T = out.shape[0]
    total, parts = 0.0, np.zeros(3)
    wsum = sum(weights[:T])
    for t in range(T):
        ls = (lo[t] - lr[t]).abs().mean()
        lg = (laplacian(lo[t]) - laplacian(lr[t])).abs().mean()
        lt = ((lo[t] - lo[t - 1]) - (lr[t] - lr[t - 1])).abs().mean() if t > 0 else torch.zeros(())
        l = 0.8 * ls + 0.1 * lg + 0.1 * lt
        total = total + weights[t] * l
        parts += weights[t] * np.array([ls.item(), lg.item(), lt.item()])
    return total / wsum, parts / wsum


def evaluate_denoiser(model, seqs):
    """Full-frame metrics (metrics.py) on sequences; returns a summary dict."""
    import metrics as M
    res = []
    model.eval()
    with torch.no_grad():
        for s in seqs:
            b = {k: torch.from_numpy(v[:, None]) for k, v in s.items()}
            out = run_sequence(model, b)[:, 0].numpy()
            res.append(M.sequence_metrics(out, s["reference"]))
    model.train()
    return dict(final_psnr=float(np.mean([r["final"]["psnr"] for r in res])),
                final_rmse=float(np.mean([r["final"]["rmse"] for r in res])),
                mean_psnr=float(np.mean([r["mean_psnr"] for r in res])),
                temporal=float(np.mean([r["mean_temporal"] for r in res])))


# --- DeepFocus data ------------------------------------------------------------------

def crop_mask(c, y, x, H, W, band):
    """[1, c, c] loss mask of the crop at (y, x) of an H x W frame: 0 in a band
    along the crop edges that lie inside the frame (the blur there depends on
    pixels outside the crop); real frame borders stay in."""
    mask = np.ones((1, c, c), np.float32)
    if y > 0:
        mask[:, :band] = 0
    if y + c < H:
        mask[:, -band:] = 0
    if x > 0:
        mask[:, :, :band] = 0
    if x + c < W:
        mask[:, :, -band:] = 0
    return mask


def flip_and_expose(out, r):
    """Random flips and transpose of every array in out, then (p 0.3) an
    exposure jitter x e^U(-0.7, 0.7) of color and reference."""
    if r.random() < 0.5:
        out = {k: a[..., ::-1] for k, a in out.items()}
    if r.random() < 0.5:
        out = {k: a[..., ::-1, :] for k, a in out.items()}
    if r.random() < 0.5:
        out = {k: np.swapaxes(a, -1, -2) for k, a in out.items()}
    e = math.exp(r.uniform(-0.7, 0.7)) if r.random() < 0.3 else 1.0
    out = {k: np.ascontiguousarray(a) for k, a in out.items()}
    out["color"] = out["color"] * e
    out["reference"] = out["reference"] * e
    return out


class FocusSampler:
    def __init__(self, views, crop=64, seed=0):
        self.views, self.crop = views, crop
        self.rng = random.Random(seed)

    def one(self):
        r = self.rng
        v = self.views[r.randrange(len(self.views))]
        _, H, W = v["color"].shape
        c = self.crop
        y, x = 2 * r.randrange((H - c) // 2 + 1), 2 * r.randrange((W - c) // 2 + 1)
        out = {k: v[k][:, y:y + c, x:x + c] for k in ("color", "depth", "reference")}
        out["mask"] = crop_mask(c, y, x, H, W, 8)
        out = flip_and_expose(out, r)
        out["focus"] = np.full((1, 1, 1), v["focus"], np.float32)
        out["aperture"] = np.full((1, 1, 1), v["aperture"], np.float32)
        out["focal_px"] = np.full((1, 1, 1), v["focal_px"], np.float32)
        return out

    def batch(self, n):
        items = [self.one() for _ in range(n)]
        return {k: torch.from_numpy(np.stack([it[k] for it in items], 0)) for k in items[0]}


def ttm(x):
    """The metrics' tone map (x/(1+x))^(1/2.2), with 1e-4 added before the
    power so that its gradient stays finite at 0."""
    x = torch.clamp(x, min=0)
    return (x / (1 + x) + 1e-4) ** (1 / 2.2)


def focus_loss(out, ref, mask=None, space="log"):
    """L1 + 0.5 * L1 of x/y gradients in log1p space (space="log") or in the
    metrics' tone-mapped space (space="tm"), averaged over mask."""
    f = ttm if space == "tm" else tlog
    lo, lr = f(out), f(ref)
    if mask is None:
        mask = torch.ones_like(lo[:, :1])
    den = lambda m: m.sum() * lo.shape[1] + 1e-6
    l1 = ((lo - lr).abs() * mask).sum() / den(mask)
    mx = mask[..., 1:] * mask[..., :-1]
    my = mask[..., 1:, :] * mask[..., :-1, :]
    gx = (((lo[..., 1:] - lo[..., :-1]) - (lr[..., 1:] - lr[..., :-1])).abs() * mx).sum() / den(mx)
    gy = (((lo[..., 1:, :] - lo[..., :-1, :]) - (lr[..., 1:, :] - lr[..., :-1, :])).abs() * my).sum() / den(my)
    return l1 + 0.5 * (gx + gy), np.array([l1.item(), gx.item() + gy.item()])


def evaluate_focus(model, views):
    import metrics as M
    ps, rs, ps_in = [], [], []
    model.eval()
    with torch.no_grad():
        for v in views:
            t = lambda a: torch.from_numpy(np.asarray(a, np.float32))[None]
            out = model(t(v["color"]), t(v["depth"]), torch.full((1, 1, 1, 1), v["focus"]),
                        torch.full((1, 1, 1, 1), v["aperture"]), torch.full((1, 1, 1, 1), v["focal_px"]))[0].numpy()
            ps.append(M.psnr(out, v["reference"]))
            rs.append(M.rmse(out, v["reference"]))
            ps_in.append(M.psnr(v["color"], v["reference"]))
    model.train()
    return dict(psnr=float(np.mean(ps)), rmse=float(np.mean(rs)), psnr_input=float(np.mean(ps_in)))


# --- Multifocal data -----------------------------------------------------------------

def stack_band(stack, diopters, band_min=8):
    """Pixels a blur on this stack reaches: the largest retinal radius of any
    plane (at `diopters`) at any of the stack's accommodations, at least band_min."""
    worst = max(abs(float(d) - p) for d in stack["diopter"] for p in (min(diopters), max(diopters)))
    return max(band_min, int(math.ceil(stack["aperture"] * stack["focal_px"] * worst)) + 1)


class StackSampler:
    """Random crops of focal stacks, with `accommodations` of the K references."""

    def __init__(self, stacks, diopters, crop=64, accommodations=4, seed=0):
        self.stacks, self.diopters, self.crop, self.acc = stacks, diopters, crop, accommodations
        self.rng = random.Random(seed)

    def one(self):
        r = self.rng
        s = self.stacks[r.randrange(len(self.stacks))]
        _, H, W = s["color"].shape
        c = min(self.crop, H, W) // 2 * 2
        y, x = 2 * r.randrange((H - c) // 2 + 1), 2 * r.randrange((W - c) // 2 + 1)
        pick = sorted(r.sample(range(len(s["focus_m"])), min(self.acc, len(s["focus_m"]))))
        out = {"color": s["color"][:, y:y + c, x:x + c], "depth": s["depth"][:, y:y + c, x:x + c],
               "reference": s["reference"][pick, :, y:y + c, x:x + c]}
        out["mask"] = crop_mask(c, y, x, H, W, min(stack_band(s, self.diopters), c // 4))
        out = flip_and_expose(out, r)
        out["focus"] = np.asarray(s["focus_m"])[pick].astype(np.float32)
        out["aperture"] = np.full((1, 1, 1), s["aperture"], np.float32)
        out["focal_px"] = np.full((1, 1, 1), s["focal_px"], np.float32)
        return out

    def batch(self, n):
        items = [self.one() for _ in range(n)]
        return {k: torch.from_numpy(np.stack([it[k] for it in items], 0)) for k in items[0]}


def retinal_stack(planes, model, focus, aperture, focal_px):
    """planes [N, 3M, H, W]; focus [N, J] m -> retinal images [N, J, 3, H, W]."""
    n, _, h, w = planes.shape
    p = planes.view(n, model.num_planes, 3, h, w)
    return torch.stack([torch.stack([R.retinal_image(p[i], model.distances, float(f), float(aperture[i]),
                                                     float(focal_px[i])) for f in focus[i]], 0)
                        for i in range(n)], 0)


def multifocal_loss(model, b, space="log"):
    planes = model(b["color"], b["depth"], b["aperture"], b["focal_px"])
    ret = retinal_stack(planes, model, b["focus"], b["aperture"].flatten(), b["focal_px"].flatten())
    n, j = ret.shape[:2]
    mask = b["mask"][:, None].expand(n, j, *b["mask"].shape[1:]).reshape(n * j, 1, *b["mask"].shape[2:])
    return focus_loss(ret.reshape(n * j, *ret.shape[2:]), b["reference"].reshape(n * j, *ret.shape[2:]),
                      mask, space)


def evaluate_multifocal(model, stacks):
    """Mean tone-mapped PSNR of the retinal image over all accommodations of
    all stacks: the model's, the linear depth blend's and the input's."""
    import metrics as M
    ps, ps_lin, ps_in = [], [], []
    model.eval()
    with torch.no_grad():
        for s in stacks:
            t = lambda a: torch.from_numpy(np.asarray(a, np.float32))[None]
            one = torch.full((1, 1, 1, 1), 1.0)
            planes = model(t(s["color"]), t(s["depth"]), one * s["aperture"], one * s["focal_px"])[0]
            lin = R.linear_depth_blend(t(s["color"]), t(s["depth"]), model.diopters)[0]
            planes = planes.view(model.num_planes, 3, *planes.shape[-2:])
            for f, ref in zip(s["focus_m"], s["reference"]):
                ret = R.retinal_image(planes, model.distances, float(f), s["aperture"], s["focal_px"])
                ret_lin = R.retinal_image(lin, model.distances, float(f), s["aperture"], s["focal_px"])
                ps.append(M.psnr(ret.numpy(), ref))
                ps_lin.append(M.psnr(ret_lin.numpy(), ref))
                ps_in.append(M.psnr(s["color"], ref))
    model.train()
    return dict(psnr=float(np.mean(ps)), psnr_linear_blend=float(np.mean(ps_lin)),
                psnr_input=float(np.mean(ps_in)))


# --- Light-field data -----------------------------------------------------------------

def lf_band(model, band_min=8):
    """Pixels a view's value depends on beyond its own: the largest whole-pixel
    shift of the layered warp, plus band_min for the net's reach."""
    return (model.views - 1) // 2 * (model.layers - 1) + band_min


class LightFieldSampler:
    """Random crops of light fields, the view grid remapped with each flip."""

    def __init__(self, fields, crop=64, band=8, seed=0):
        self.fields, self.crop, self.band = fields, crop, band
        self.rng = random.Random(seed)

    def one(self):
        r = self.rng
        f = self.fields[r.randrange(len(self.fields))]
        _, H, W = f["color"].shape
        c = min(self.crop, H, W) // 2 * 2
        y, x = 2 * r.randrange((H - c) // 2 + 1), 2 * r.randrange((W - c) // 2 + 1)
        col, dep = f["color"][:, y:y + c, x:x + c], f["depth"][:, y:y + c, x:x + c]
        views = f["views"][..., y:y + c, x:x + c]              # [N, N, 3, c, c]
        if r.random() < 0.5:                                   # columns j <-> N-1-j
            col, dep, views = col[..., ::-1], dep[..., ::-1], views[:, ::-1, ..., ::-1]
        if r.random() < 0.5:                                   # rows i <-> N-1-i
            col, dep, views = col[..., ::-1, :], dep[..., ::-1, :], views[::-1, :, ..., ::-1, :]
        if r.random() < 0.5:                                   # (i, j) <-> (j, i)
            col, dep = np.swapaxes(col, -1, -2), np.swapaxes(dep, -1, -2)
            views = np.swapaxes(np.swapaxes(views, -1, -2), 0, 1)
        e = math.exp(r.uniform(-0.7, 0.7)) if r.random() < 0.3 else 1.0
        n = views.shape[0]
        return dict(color=np.ascontiguousarray(col) * e, depth=np.ascontiguousarray(dep),
                    reference=np.ascontiguousarray(views).reshape(n * n * 3, c, c) * e,
                    mask=crop_mask(c, y, x, H, W, min(self.band, c // 4)),
                    eyebox=np.full((1, 1, 1), f["eyebox_m"], np.float32),
                    focal_px=np.full((1, 1, 1), f["focal_px"], np.float32))

    def batch(self, n):
        items = [self.one() for _ in range(n)]
        return {k: torch.from_numpy(np.stack([it[k] for it in items], 0).astype(np.float32)) for k in items[0]}


def off_centre(t, n):
    """[B, 3 N^2, H, W] -> [B * (N^2 - 1), 3, H, W], the centre view left out."""
    b, _, h, w = t.shape
    t = t.reshape(b, n * n, 3, h, w)
    keep = [k for k in range(n * n) if k != (n * n) // 2]
    return t[:, keep].reshape(b * len(keep), 3, h, w)


def lightfield_loss(model, b, space="log"):
    out = torch.cat(model(b["color"], b["depth"], b["eyebox"], b["focal_px"]), 1)
    n = model.views
    mask = b["mask"][:, None].expand(-1, n * n - 1, -1, -1, -1).reshape(-1, 1, *b["mask"].shape[2:])
    return focus_loss(off_centre(out, n), off_centre(b["reference"], n), mask, space)


_DIBR = {}


def dibr_psnrs(field, n):
    """PSNR of `fovea baseline lightfield-dibr` per off-centre view of the
    light field (None when build/host/fovea is not built); cached per file."""
    import subprocess
    import tempfile
    import metrics as M
    exe = os.environ.get("FOVEA_BIN") or os.path.join(D.ROOT, "build", "host", "fovea")
    src = field["prefix"] + "_center.exr"
    if src not in _DIBR:
        _DIBR[src] = None
        if os.path.exists(exe):
            with tempfile.TemporaryDirectory() as tmp:
                r = subprocess.run([exe, "baseline", "lightfield-dibr", "--views", str(n), "--frames", src,
                                    "--out", tmp], capture_output=True, text=True)
                if r.returncode == 0:
                    stem = os.path.join(tmp, os.path.basename(field["prefix"]) + "_center")
                    got = [D.layers(D.read_exr(f"{stem}_v{i:02d}_{j:02d}.exr")[0], [("color", "RGB")], stem)["color"]
                           for i in range(n) for j in range(n)]
                    _DIBR[src] = [M.psnr(g, field["views"][k // n, k % n])
                                  for k, g in enumerate(got) if k != (n * n) // 2]
    return _DIBR[src]


def evaluate_lightfield(model, fields):
    """Mean and worst tone-mapped PSNR over the off-centre views of every
    light field: the model's, the centre view's unwarped and DIBR's."""
    import metrics as M
    n = model.views
    ps, ps_in, ps_dibr = [], [], []
    model.eval()
    with torch.no_grad():
        for f in fields:
            t = lambda a: torch.from_numpy(np.asarray(a, np.float32))[None]
            one = torch.full((1, 1, 1, 1), 1.0)
            out = torch.cat(model(t(f["color"]), t(f["depth"]), one * f["eyebox_m"], one * f["focal_px"]), 1)[0].numpy()
            for k in range(n * n):
                if k != (n * n) // 2:
                    ps.append(M.psnr(out[3 * k:3 * k + 3], f["views"][k // n, k % n]))
                    ps_in.append(M.psnr(f["color"], f["views"][k // n, k % n]))
            ps_dibr.extend(dibr_psnrs(f, n) or [])
    model.train()
    ev = dict(psnr=float(np.mean(ps)), psnr_worst=float(np.min(ps)), psnr_centre_view=float(np.mean(ps_in)))
    if ps_dibr:
        ev.update(psnr_dibr=float(np.mean(ps_dibr)), psnr_dibr_worst=float(np.min(ps_dibr)))
    return ev


def load_light_fields(root, views):
    out = []
    for p in D.list_light_fields(root):
        f = D.load_light_field(p)
        if f["views"].shape[0] != views:
            raise SystemExit(f"{p}: a {f['views'].shape[0]}x{f['views'].shape[0]} light field, "
                             f"the model makes {views}x{views} views")
        f["prefix"] = p
        out.append(f)
    return out


# --- checkpoints ------------------------------------------------------------------------

def save_checkpoint(path, model, opt, sampler, step, elapsed, hist, ema):
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    blob = dict(model=model.state_dict(), opt=opt.state_dict(), step=step, elapsed=elapsed, hist=hist,
                ema=ema, sampler_rng=sampler.rng.getstate(), torch_rng=torch.get_rng_state())
    tmp = path + ".tmp"
    torch.save(blob, tmp)
    os.replace(tmp, path)


def load_checkpoint(path, model, opt, sampler):
    blob = torch.load(path, map_location="cpu")
    model.load_state_dict(blob["model"])
    opt.load_state_dict(blob["opt"])
    sampler.rng.setstate(blob["sampler_rng"])
    torch.set_rng_state(blob["torch_rng"])
    return blob["step"], blob["elapsed"], blob["hist"], blob["ema"]


def write_log(path, name, args, hist):
    if not path:
        return
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(dict(name=name, args=vars(args), history=hist), f, indent=1)
    os.replace(tmp, path)


def rescan_sequences(droot, dirs, sampler, max_seqs=0):
    """Adds sequences finished under droot since dirs was listed (a render
    still writing in the background) to the sampler; dirs is extended."""
    new = [d for d in D.list_sequences(droot) if d not in dirs]
    if max_seqs:
        new = new[:max(0, max_seqs - len(dirs))]
    for d in new:
        sampler.seqs.append(D.load_sequence(d))
        dirs.append(d)
    if new:
        print(f"[train] rescan: {len(new)} new sequences, {len(dirs)} in all", flush=True)


# --- main ------------------------------------------------------------------------------

def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("name", choices=list(Z.ZOO))
    ap.add_argument("--data", default=None)
    ap.add_argument("--val", default=None, help="validation set (default: tests/data fixtures)")
    ap.add_argument("--minutes", type=float, default=10)
    ap.add_argument("--batch", type=int, default=None)
    ap.add_argument("--crop", type=int, default=64)
    ap.add_argument("--accommodations", type=int, default=4,
                    help="multifocal: references of each stack per item")
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--warmup", type=int, default=0, help="linear lr warm-up steps")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--loss-space", choices=["log", "tm"], default="log",
                    help="DeepFocus, multifocal, lightfield: the loss in log1p or in the metrics' tone-mapped space")
    ap.add_argument("--max-seqs", type=int, default=0)
    ap.add_argument("--rescan-minutes", type=float, default=0,
                    help="denoisers: every so often add sequences finished under --data since the start")
    ap.add_argument("--log", default=None)
    ap.add_argument("--no-export", action="store_true")
    ap.add_argument("--resume", action="store_true",
                    help="continue from --checkpoint if it exists, else start from models/<name>.pt")
    ap.add_argument("--checkpoint", default=None, help="default data/checkpoints/<name>.ckpt")
    ap.add_argument("--ckpt-minutes", type=float, default=2.0)
    ap.add_argument("--eval-minutes", type=float, default=0,
                    help="validation interval (default max(1, --minutes / 8) minutes)")
    ap.add_argument("--out-dir", default=Z.MODELS_DIR, help="where <name>.pt/.onnx go")
    ap.add_argument("--note", default="", help="appended to the .pt's `trained` field (e.g. 'smoke model')")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    family, _ = Z.ZOO[a.name]
    focus, multifocal, lightfield = family == "deepfocus", family == "multifocal", family == "lightfield"
    sub = {"deepfocus": ("focus_train", "focus"), "multifocal": ("stack_train", "display"),
           "lightfield": ("lf_train", "display")}.get(family, ("train", "denoise"))
    droot = a.data or os.path.join(D.ROOT, "data", sub[0])
    vroot = a.val or os.path.join(D.ROOT, "tests", "data", sub[1])
    ckpt = a.checkpoint or os.path.join(D.ROOT, "data", "checkpoints", a.name + ".ckpt")
    t_load = time.time()
    if lightfield:
        proto = Z.build_zoo(a.name)
        train, val = load_light_fields(droot, proto.views), load_light_fields(vroot, proto.views)
        sampler = LightFieldSampler(train, a.crop, lf_band(proto), a.seed)
        batch = a.batch or 4
    elif multifocal:
        train = [D.load_focal_stack(p) for p in D.list_focal_stacks(droot)]
        val = [D.load_focal_stack(p) for p in D.list_focal_stacks(vroot)]
        sampler = StackSampler(train, Z.build_zoo(a.name).diopters, a.crop, a.accommodations, a.seed)
        batch = a.batch or 4
    elif focus:
        train = [D.load_focus_view(p) for p in D.list_focus_views(droot)]
        val = [D.load_focus_view(p) for p in D.list_focus_views(vroot)]
        sampler = FocusSampler(train, a.crop, a.seed)
        batch = a.batch or 8
    else:
        dirs = D.list_sequences(droot)
        if a.max_seqs:
            dirs = dirs[:a.max_seqs]
        train = [D.load_sequence(d) for d in dirs]
        val = [D.load_sequence(d, use_cache=False) for d in D.list_sequences(vroot)]
        sampler = SequenceSampler(train, 7, a.crop, 0.1, a.seed)
        batch = a.batch or 4
    if not train:
        raise SystemExit(f"no training data under {droot}")
    print(f"[train] {a.name}: {len(train)} training items from {droot}, {len(val)} validation from "
          f"{vroot} (loaded in {time.time() - t_load:.1f}s)", flush=True)

    resumed = a.resume and os.path.exists(ckpt)
    start_pt = os.path.join(a.out_dir, a.name + ".pt")
    if a.resume and not resumed and not os.path.exists(start_pt):
        print(f"[train] {a.name}: no {ckpt} and no {start_pt}: starting from fresh weights", flush=True)
    model = Z.load_zoo(a.name, start_pt) if a.resume and not resumed and os.path.exists(start_pt) \
        else Z.build_zoo(a.name)
    model.train()
    opt = torch.optim.Adam(model.parameters(), lr=a.lr, betas=(0.9, 0.99))
    hist, step, ema, done = [], 0, None, 0.0
    if resumed:
        step, done, hist, ema = load_checkpoint(ckpt, model, opt, sampler)
        print(f"[train] {a.name}: resumed from {ckpt} at step {step}, {done:.0f}s trained", flush=True)
    budget = a.minutes * 60.0
    t0 = time.time() - done                    # the schedule counts the time already trained
    eval_every = a.eval_minutes * 60.0 if a.eval_minutes > 0 else max(60.0, budget / 8)
    next_eval = 0.0 if not hist else hist[-1]["t"] + eval_every
    next_ckpt = done + a.ckpt_minutes * 60.0
    next_scan = done + a.rescan_minutes * 60.0
    evaluate = evaluate_lightfield if lightfield else evaluate_multifocal if multifocal else evaluate_focus if focus else evaluate_denoiser
    bar = Progress(f"[train] {a.name}", budget, "steps")
    while True:
        el = time.time() - t0
        if el >= budget:
            break
        lr = 5e-5 + 0.5 * (a.lr - 5e-5) * (1 + math.cos(math.pi * min(el / budget, 1.0)))
        if step < a.warmup:                       # linear warm-up
            lr *= (step + 1) / a.warmup
        for g in opt.param_groups:
            g["lr"] = lr
        b = sampler.batch(batch)
        if lightfield:
            loss, parts = lightfield_loss(model, b, a.loss_space)
        elif multifocal:
            loss, parts = multifocal_loss(model, b, a.loss_space)
        elif focus:
            out = model(b["color"], b["depth"], b["focus"], b["aperture"], b["focal_px"])
            loss, parts = focus_loss(out, b["reference"], b["mask"], a.loss_space)
        else:
            out = run_sequence(model, b)
            loss, parts = denoise_loss(out, b["reference"], FRAME_WEIGHTS)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        step += 1
        ema = loss.item() if ema is None else 0.95 * ema + 0.05 * loss.item()
        bar.update(el, rate_of=step, note=f", loss {ema:.4f}")
        if step % 20 == 0:
            bar.clear()
            print(f"[train] {a.name} step {step} t {el:.0f}s lr {lr:.2e} loss {ema:.4f} "
                  f"parts {' '.join(f'{p:.4f}' for p in parts)}", flush=True)
        if val and el >= next_eval:
            ev = evaluate(model, val)
            ev.update(step=step, t=round(el, 1), loss=ema)
            hist.append(ev)
            bar.clear()
            print(f"[eval] {a.name} {json.dumps(ev)}", flush=True)
            next_eval = el + eval_every
        if a.rescan_minutes > 0 and not (focus or multifocal or lightfield) and el >= next_scan:
            rescan_sequences(droot, dirs, sampler, a.max_seqs)
            next_scan = el + a.rescan_minutes * 60.0
        if el >= next_ckpt:
            save_checkpoint(ckpt, model, opt, sampler, step, el, hist, ema)
            write_log(a.log, a.name, a, hist)
            next_ckpt = el + a.ckpt_minutes * 60.0
    bar.clear()
    ev = evaluate(model, val) if val else {}
    ev.update(step=step, t=round(time.time() - t0, 1), loss=ema)
    hist.append(ev)
    print(f"[eval] {a.name} final {json.dumps(ev)}", flush=True)
    save_checkpoint(ckpt, model, opt, sampler, step, min(time.time() - t0, budget), hist, ema)
    info = dict(trained=f"{step} steps, {a.minutes} min, batch {batch}, crop {a.crop}, "
                        f"{len(train)} items from {os.path.relpath(droot, D.ROOT)}" + (f"; {a.note}" if a.note else ""),
                history=hist)
    pt = os.path.join(a.out_dir, a.name + ".pt")
    Z.save_zoo(a.name, model.eval(), path=pt, extra=info)
    write_log(a.log, a.name, a, hist)
    if not a.no_export:
        path = os.path.join(a.out_dir, a.name + ".onnx")
        m = Z.load_zoo(a.name, pt)
        E.export(m, path, a.name, {"fovea.zoo_trained": info["trained"]})
        print(f"[train] exported {path}; onnx_ref check max rel err {E.verify(m, path):.1e}", flush=True)


if __name__ == "__main__":
    main()
