"""Fovea model zoo: PyTorch modules exported to ONNX for the Fovea importer.

Families
  rdae      recurrent denoising autoencoder (Chaitanya et al. 2017)
  unet      the same U-Net without recurrence (comparison baseline)
  kpcn      the RDAE predicting per-pixel filter weights (KPCN, Bako et al. 2017)
  deepfocus varifocal defocus network (Xiao et al. 2018)
  multifocal multifocal-display decomposition (DeepFocus' multifocal model)
  lightfield near-eye light-field views from RGB-D (DeepFocus' light-field model)

Every module takes the *raw* frame tensors named after the EXR layers of the
frame format and does all pre/post-processing in the graph, so the exported
ONNX file is self-contained (see docs/model-format.md and docs/zoo.md):

  denoisers (rdae, unet, kpcn):  forward(color, albedo, normal, depth, roughness, *states)
                  -> (color_out, *new_states)
  deepfocus:  forward(color, depth, focus, aperture, focal_px) -> color_out
  multifocal: forward(color, depth, aperture, focal_px) -> planes (M*3 channels)
  lightfield: forward(color, depth, eyebox, focal_px) -> N*N views (3 channels each)

Only ONNX ops the Fovea importer supports are emitted (Conv, LeakyRelu, Elu,
Relu, MaxPool, Resize nearest, Concat, Add, Sub, Mul, Div, Log, Exp, Max,
Clip, Tanh, SpaceToDepth, DepthToSpace, Constant, for lightfield Pad and
Slice, and for kpcn Softmax and
ai.fovea.KernelApply).  export.py checks that.

load_zoo(name) rebuilds the exact exported module from models/<name>.pt.
"""
import math
import os

import torch
import torch.nn as nn
import torch.nn.functional as F

from kernel_apply import kernel_apply

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
MODELS_DIR = os.path.join(ROOT, "models")

# Name -> (family, constructor kwargs).  docs/zoo.md lists the same table.
ZOO = {
    "rdae8": ("rdae", dict(base=8, levels=4, recurrent=True, residual=True)),
    "rdae16": ("rdae", dict(base=16, levels=4, recurrent=True, residual=True)),
    "rdae32": ("rdae", dict(base=32, levels=4, recurrent=True, residual=True)),
    "unet16": ("unet", dict(base=16, levels=4, recurrent=False, residual=True)),
    "kpcn16": ("kpcn", dict(base=16, levels=4, kernel_size=5, residual=False)),
    "deepfocus": ("deepfocus", dict(width=32, depth=8, gated=True, radii=(1, 2, 3, 5, 8))),
    "multifocal": ("multifocal", dict(width=32, depth=8, diopters=(0.2, 0.8, 1.4, 2.0))),
    "lightfield": ("lightfield", dict(width=32, depth=8, views=3, layers=8)),
}

# Families not yet shipped as models/<name>.onnx (issue 14's kernel-predicting
# denoiser trains outside models/, so that it does not join the zoo test
# matrix before it earns its place); export.py and evaluate.py default to SHIPPED
STAGED = ("kpcn16",)
SHIPPED = [n for n in ZOO if n not in STAGED]

ALBEDO_EPS = 0.01   # demodulation: irradiance = color / (min(albedo, 1) + eps)
# Cycles' Denoising Albedo of an emitter or the sky is its emission (up to 210
# in data/eval), not a reflectance: demodulating by it would remodulate every
# error in the irradiance by that factor (docs/zoo.md)
ALBEDO_MAX = 1.0
SLOPE = 0.1         # LeakyReLU slope (Chaitanya 2017)


def level_channels(base, levels):
    """Channel counts of the encoder levels 0..levels (the last is the
    bottleneck): base * (4/3)^i rounded, e.g. 32 -> 32 43 57 76 101."""
    return [int(round(base * (4.0 / 3.0) ** i)) for i in range(levels + 1)]


def recip(x):
    """1/x as an ONNX Div (a plain `1.0 / x` exports as Reciprocal)."""
    return torch.div(torch.tensor(1.0, dtype=x.dtype), x)


def conv3(cin, cout):
    return nn.Conv2d(cin, cout, 3, padding=1)


class RecurrentBlock(nn.Module):
    """a = LReLU(conv(x)); h_t = LReLU(conv(LReLU(conv(concat(a, h_{t-1})))));
    output h_t.  Without recurrence the hidden path sees only a."""

    def __init__(self, cin, c, recurrent):
        super().__init__()
        self.recurrent = recurrent
        self.conv_x = conv3(cin, c)
        self.conv_h1 = conv3(2 * c if recurrent else c, c)
        self.conv_h2 = conv3(c, c)

    def forward(self, x, h_prev=None):
        a = F.leaky_relu(self.conv_x(x), SLOPE)
        if self.recurrent:
            a = torch.cat([a, h_prev], dim=1)
        h = F.leaky_relu(self.conv_h1(a), SLOPE)
        return F.leaky_relu(self.conv_h2(h), SLOPE)


def denoise_features(color, albedo, normal, depth, roughness):
    """In-graph input transform shared by the denoisers.  Returns the network
    input (11 channels; the albedo itself, unclamped), the modulation term
    min(albedo, 1) + eps and the linear demodulated irradiance."""
    mod = torch.clamp(albedo, max=ALBEDO_MAX) + ALBEDO_EPS
    irr_lin = torch.relu(color) / mod                     # demodulate
    irr = torch.log(irr_lin + 1.0)                        # log1p (HDR)
    dn = recip(depth + 1.0)                               # depth -> (0, 1]
    return torch.cat([irr, albedo, normal, dn, roughness], dim=1), mod, irr_lin


BOX_PASSES = 3      # three 3x3 box filters = a 7x7 pyramid-shaped filter


def box_base(irr_lin, depth, box3, box1):
    """log1p of the box-filtered irradiance, normalised at the frame border:
    B(irr) / B(1) with B three passes of a fixed 3x3 box Conv (zero padded).
    The constant image is made in-graph as depth*0+1, so it is a Mul and an Add."""
    b, one = irr_lin, depth * 0.0 + 1.0
    for _ in range(BOX_PASSES):
        b = F.conv2d(b, box3, padding=1)
        one = F.conv2d(one, box1, padding=1)
    return torch.log(b / one + 1.0)


class DenoiseUNet(nn.Module):
    """RDAE (recurrent=True) or plain U-Net (recurrent=False).

    residual=True (every zoo denoiser): the network also sees, and its output
    is added to, log1p of a box-filtered irradiance (box_base).  With the few
    hundred CPU training steps the zoo can afford, this base is what makes the
    models usable: rdae8 without it reached 12.8 dB on the fixtures after 350
    steps (colour and level still wrong), and with it 30.3 dB after 80 steps.

    levels poolings (2x2 max) -> frame size must be a multiple of 2^levels.
    Encoder level i (resolution 1/2^i, i < levels) and the bottleneck
    (i = levels) each have one RecurrentBlock; state i has level_channels[i]
    channels at 1/2^i resolution.  Decoder: nearest x2 upsample, concat skip,
    two 3x3 conv + LReLU; a final 3x3 conv to 3 channels (log irradiance)."""

    IN_CH = 11

    def __init__(self, base=16, levels=4, recurrent=True, residual=False):
        super().__init__()
        self.base, self.levels, self.recurrent, self.residual = base, levels, recurrent, residual
        ch = level_channels(base, levels)
        self.channels = ch
        if residual:
            box3 = torch.zeros(3, 3, 3, 3)
            for c in range(3):
                box3[c, c] = 1.0 / 9.0
            self.register_buffer("box3", box3)
            self.register_buffer("box1", torch.full((1, 1, 3, 3), 1.0 / 9.0))
        self.enc = nn.ModuleList()
        cin = self.IN_CH + (3 if residual else 0)
        for i in range(levels + 1):
            self.enc.append(RecurrentBlock(cin, ch[i], recurrent))
            cin = ch[i]
        self.dec = nn.ModuleList()
        for i in reversed(range(levels)):
            self.dec.append(nn.ModuleList([conv3(ch[i + 1] + ch[i], ch[i]), conv3(ch[i], ch[i])]))
        self.out = conv3(ch[0], self.out_channels())

    def out_channels(self):
        return 3

    @property
    def num_states(self):
        return self.levels + 1 if self.recurrent else 0

    def state_shapes(self, h, w):
        return [(1, self.channels[i], h >> i, w >> i) for i in range(self.num_states)]

    def zero_states(self, n, h, w, device=None):
        return [torch.zeros(n, self.channels[i], h >> i, w >> i, device=device)
                for i in range(self.num_states)]

    def trunk(self, color, albedo, normal, depth, roughness, states, with_base):
        """The U-Net: (last decoder features, new states, mod, irr_lin, base)."""
        x, mod, irr_lin = denoise_features(color, albedo, normal, depth, roughness)
        base = None
        if with_base:
            base = box_base(irr_lin, depth, self.box3, self.box1)
            x = torch.cat([x, base], dim=1)
        skips, new_states = [], []
        for i, blk in enumerate(self.enc):
            h = blk(x, states[i] if self.recurrent else None)
            if self.recurrent:
                new_states.append(h)
            if i < self.levels:
                skips.append(h)
                x = F.max_pool2d(h, 2)
            else:
                x = h
        for j, (c1, c2) in enumerate(self.dec):
            i = self.levels - 1 - j
            x = F.interpolate(x, scale_factor=2.0, mode="nearest")
            x = torch.cat([x, skips[i]], dim=1)
            x = F.leaky_relu(c1(x), SLOPE)
            x = F.leaky_relu(c2(x), SLOPE)
        return x, new_states, mod, irr_lin, base

    def forward(self, color, albedo, normal, depth, roughness, *states):
        x, new_states, mod, irr_lin, base = self.trunk(color, albedo, normal, depth, roughness, states,
                                                       self.residual)
        y = self.out(x)
        if self.residual:
            y = y + base
        out = torch.relu((torch.exp(y) - 1.0) * mod)          # inverse log1p, remodulate, clamp
        return (out, *new_states)


class KernelDenoise(DenoiseUNet):
    """Kernel-predicting RDAE (KPCN, Bako et al. 2017, at small k): the RDAE
    trunk (recurrent blocks at every encoder level, the box-filtered base as an
    input), whose last 3x3 conv predicts k*k logits per pixel; Softmax over
    them gives normalised weights, and KernelApply (kernel_apply.py) filters
    the linear demodulated irradiance color / (min(albedo, 1) + eps) with them;
    the result is remodulated.  So the output is a convex combination of
    demodulated input pixels of the k x k window, times the albedo: it cannot
    invent energy.  The logits start at zero (a k x k box filter).

    residual=True adds 3 more output channels y_r, a log-space correction:
    out = relu((exp(log1p(filtered) + y_r) - 1) * mod), starting at zero."""

    def __init__(self, base=16, levels=4, kernel_size=5, residual=False):
        if kernel_size < 1 or kernel_size % 2 == 0:
            raise ValueError(f"kpcn: kernel_size {kernel_size} must be odd and positive")
        self.kernel_size, self.kp_residual = kernel_size, residual
        super().__init__(base=base, levels=levels, recurrent=True, residual=True)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def out_channels(self):
        return self.kernel_size ** 2 + (3 if self.kp_residual else 0)

    def forward(self, color, albedo, normal, depth, roughness, *states):
        x, new_states, mod, irr_lin, _ = self.trunk(color, albedo, normal, depth, roughness, states, True)
        y = self.out(x)
        k2 = self.kernel_size ** 2
        logits = y[:, :k2] if self.kp_residual else y
        filt = kernel_apply(irr_lin, F.softmax(logits, dim=1), self.kernel_size)
        if self.kp_residual:
            out = torch.relu((torch.exp(torch.log(filt + 1.0) + y[:, k2:]) - 1.0) * mod)
        else:
            out = filt * mod                  # weights >= 0 and irr_lin >= 0: no clamp needed
        return (out, *new_states)


# --- DeepFocus -------------------------------------------------------------------

def space_to_depth(x, r):
    """ONNX SpaceToDepth: out channel = (dy*r + dx)*C + c."""
    n, c, h, w = x.shape
    x = x.reshape(n, c, h // r, r, w // r, r)
    x = x.permute(0, 3, 5, 1, 2, 4)
    return x.reshape(n, c * r * r, h // r, w // r)


def depth_to_space(x, r):
    """ONNX DepthToSpace, mode DCR (the inverse of space_to_depth)."""
    n, c, h, w = x.shape
    x = x.reshape(n, r, r, c // (r * r), h, w)
    x = x.permute(0, 3, 4, 1, 5, 2)
    return x.reshape(n, c // (r * r), h * r, w * r)


class _S2D(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x, r):
        ctx.r = r
        return space_to_depth(x, r)

    @staticmethod
    def backward(ctx, g):
        return depth_to_space(g, ctx.r), None

    @staticmethod
    def symbolic(g, x, r):
        return g.op("SpaceToDepth", x, blocksize_i=r)


class _D2S(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x, r):
        ctx.r = r
        return depth_to_space(x, r)

    @staticmethod
    def backward(ctx, g):
        return space_to_depth(g, ctx.r), None

    @staticmethod
    def symbolic(g, x, r):
        return g.op("DepthToSpace", x, blocksize_i=r, mode_s="DCR")


class _Pad(torch.autograd.Function):
    """Zero padding by m on all four sides, exported as one ONNX Pad with
    constant pads (F.pad computes them from the shape: ConstantOfShape)."""
    @staticmethod
    def forward(ctx, x, m):
        ctx.m = m
        return F.pad(x, (m, m, m, m))

    @staticmethod
    def backward(ctx, g):
        m = ctx.m
        return g[:, :, m:-m, m:-m], None

    @staticmethod
    def symbolic(g, x, m):
        pads = g.op("Constant", value_t=torch.tensor([0, 0, m, m, 0, 0, m, m], dtype=torch.int64))
        return g.op("Pad", x, pads, mode_s="constant")


def interleaved_body(x, inp, body, outc):
    """DeepFocus' net: SpaceToDepth(2), conv inp + ELU, the body's conv + ELU
    layers with a residual add after every second, conv outc, DepthToSpace(2)."""
    x = F.elu(inp(_S2D.apply(x, 2)))
    skip = x
    for k, conv in enumerate(body):
        x = F.elu(conv(x))
        if k % 2 == 1:
            x = x + skip
            skip = x
    return _D2S.apply(outc(x), 2)


# CoC map: coc = COC_SCALE * aperture_radius[m] * |1/depth - 1/focus| [1/m]
# * focal_px / ZOO_FOCAL_PX, where focal_px = width * focal_length_mm /
# sensor_width_mm is the frame's own focal length in pixels (the graph input
# `focal_px`, bound to @fovea.focal_px: docs/frame-format.md).  The thin-lens
# blur radius in pixels is focal_px * aperture * |dD|.  The zoo model was
# trained on one camera (docs/dataset.md: 20 mm lens, 14 mm sensor, r 4-16 mm,
# 128 px wide: focal_px = ZOO_FOCAL_PX = 182.857), where coc is exactly what it
# was trained on and BLUR_PX * coc = 1.83 * coc = 1.0008 * the thin-lens radius;
# on any other camera or width coc scales with the blur in pixels, so the
# network (whose disk kernels have fixed radii in px) sees the blur it must draw.
COC_SCALE = 100.0
ZOO_FOCAL_PX = 128 * 20.0 / 14.0
MIN_DEPTH = 0.05


def disk_kernel(radius):
    """A normalised disk of `radius` px: weight clamp(radius + 0.5 - d, 0, 1)
    at distance d from the centre, as fovea baseline gather spreads a pixel."""
    n = int(math.floor(radius + 0.5 - 1e-9)) * 2 + 1   # the support: d < radius + 0.5
    c = (n - 1) / 2
    y, x = torch.meshgrid(torch.arange(n, dtype=torch.float64) - c,
                          torch.arange(n, dtype=torch.float64) - c, indexing="ij")
    k = torch.clamp(radius + 0.5 - torch.sqrt(x * x + y * y), 0, 1)
    return (k / k.sum()).float()


class DeepFocus(nn.Module):
    """Varifocal defocus (DeepFocus 'lvf-c' style, RGB at once).

    In graph: diopter = 1/max(depth, 0.05);
    coc = 100 * aperture * |diopter - 1/focus| * focal_px / ZOO_FOCAL_PX;
    x = concat(color, 0.25*diopter, coc) -> SpaceToDepth(2) -> conv3x3+ELU (width)
    -> depth-2 inner 3x3 conv+ELU layers with residual adds every second layer
    -> conv3x3 to 12 -> DepthToSpace(2) -> color + that, clamped at 0.

    gated=True (the zoo model) adds, all in the graph:
      r     = min(relu(BLUR_PX * coc), 12), the thin-lens blur radius in px of
              the frame's camera and width (1.0008 times it, as trained);
      reach = max over q of r_q - chessboard |p - q| (REACH_ITERS iterations of
              reach = max(reach, MaxPool3x3(reach) - 1)): how far a neighbour's
              blur extends over p;
      gate  = clip(2 * (reach - 0.25), 0, 1): 0 where no blur of more than a
              quarter pixel reaches p, 1 from 0.75 px on;
      s_k   = D_k(color) / D_k(1) for fixed disk kernels D_k of the radii
              `radii` (zero padded, normalised at the frame border);
    the network also sees 0.25*reach, and predicts 3 + 3K channels (y, w_1..w_K)
    at full resolution, and
      color_out = relu(color + gate * (y + sum_k w_k * (s_k - color))).
    So pixels that no blur reaches keep the input exactly, and elsewhere the
    network blends fixed disk blurs of the input (plus a free residual y)."""

    BLUR_PX = 1.83
    MAX_BLUR_PX = 12.0  # r is clipped here (the training views reach 8.3 px)
    REACH_ITERS = 10

    def __init__(self, width=32, depth=8, gated=False, radii=()):
        super().__init__()
        self.width, self.depth, self.gated, self.radii = width, depth, gated, tuple(radii)
        nin = 6 if gated else 5
        nout = 3 + 3 * len(self.radii)
        self.inp = conv3(nin * 4, width)
        self.body = nn.ModuleList([conv3(width, width) for _ in range(depth - 2)])
        self.outc = conv3(width, nout * 4)
        # start as the identity (color_out = color): the all-in-focus input is
        # already ~41 dB from the defocused reference on the fixtures, and a
        # random last layer would start at ~21 dB
        nn.init.zeros_(self.outc.weight)
        nn.init.zeros_(self.outc.bias)
        self.pads = [disk_kernel(rad).shape[-1] // 2 for rad in self.radii]
        for i, rad in enumerate(self.radii):
            k = disk_kernel(rad)
            k3 = torch.zeros(3, 3, *k.shape)
            for c in range(3):
                k3[c, c] = k
            self.register_buffer(f"disk3_{i}", k3)
            self.register_buffer(f"disk1_{i}", k[None, None].clone())
        if self.radii:
            # y_free + sum_k w_k * (s_k - color): a fixed 1x1 conv, 3 + 3K -> 3
            e = torch.zeros(3, 3 + 3 * len(self.radii), 1, 1)
            for i in range(len(self.radii) + 1):
                for c in range(3):
                    e[c, 3 * i + c] = 1.0
            self.register_buffer("sum_k", e)

    def features(self, color, depth, focus, aperture, focal_px=None):
        diop = recip(torch.clamp(depth, min=MIN_DEPTH))
        d = diop - recip(focus)
        if focal_px is None:   # training and evaluation views: the zoo camera
            focal_px = torch.full_like(aperture, ZOO_FOCAL_PX)
        # COC_SCALE / ZOO_FOCAL_PX = 0.546875 exactly (35/64)
        coc = torch.maximum(d, d * -1.0) * (aperture * (focal_px * (COC_SCALE / ZOO_FOCAL_PX)))
        return torch.cat([color, diop * 0.25, coc], dim=1), coc

    def reach_gate(self, coc):
        # Relu, not Clip's lower bound: Fovea's Relu maps NaN to 0 (Clip keeps
        # it), so a NaN focus or aperture gives gate 0, the identity, instead
        # of a NaN gate over the whole frame; finite values are unchanged
        reach = torch.clamp(torch.relu(coc * self.BLUR_PX), max=self.MAX_BLUR_PX)
        for _ in range(self.REACH_ITERS):
            reach = torch.maximum(reach, F.max_pool2d(reach, 3, 1, 1) - 1.0)
        gate = torch.clamp(reach * 2.0 - 0.5, 0.0, 1.0)
        return reach, gate

    def forward(self, color, depth, focus, aperture, focal_px=None):
        x, coc = self.features(color, depth, focus, aperture, focal_px)
        if self.gated:
            reach, gate = self.reach_gate(coc)
            x = torch.cat([x, reach * 0.25], dim=1)
        y = interleaved_body(x, self.inp, self.body, self.outc)
        if self.radii:
            one = depth * 0.0 + 1.0
            diffs = []
            for i, rad in enumerate(self.radii):
                pad = self.pads[i]
                s = F.conv2d(color, getattr(self, f"disk3_{i}"), padding=pad) / \
                    F.conv2d(one, getattr(self, f"disk1_{i}"), padding=pad)
                diffs.append(s - color)
            # y = [y_free (3), w_1 (3), ..., w_K (3)]; multiply by [1, s_1 - c, ...] and sum
            wd = y * torch.cat([one, one, one] + diffs, dim=1)
            y = F.conv2d(wd, self.sum_k)
        if self.gated:
            y = y * gate
        return torch.relu(color + y)


# --- Multifocal ------------------------------------------------------------------

def interleaved_trunk(nin, nout, width, depth):
    """The display models' net at half resolution (after SpaceToDepth(2)): an
    input conv, depth - 2 inner convs, and a last conv that starts at zero, so
    the untrained model is exactly its fixed baseline."""
    inp = conv3(nin * 4, width)
    body = nn.ModuleList([conv3(width, width) for _ in range(depth - 2)])
    outc = conv3(width, nout * 4)
    nn.init.zeros_(outc.weight)
    nn.init.zeros_(outc.bias)
    return inp, body, outc


class Multifocal(nn.Module):
    """Multifocal decomposition (DeepFocus' multifocal model, at CPU scale):
    RGB-D -> M display planes at fixed diopters (0.2/0.8/1.4/2.0 D, plane 0
    the farthest), whose sum an eye sees focused at any accommodation
    (host_tools/zoo/retinal.py, `fovea retinal`).

    Inputs: color, depth, and the optics that set how far planes blur
    against each other: aperture (the pupil radius, m) and focal_px (the
    frame's focal length in pixels).  The eye's accommodation is not an input:
    one decomposition serves every accommodation.

    In graph: diopter D = 1/max(depth, 0.05); the linear depth blend
    (`fovea baseline multifocal-linear`, Akeley 2004) as tent weights
      w_k = clip(1 - max((D_k - Dc)/(D_k - D_{k-1}), (Dc - D_k)/(D_{k+1} - D_k)), 0, 1),
    Dc = clip(D, D_0, D_{M-1}) (a missing neighbour's term left out);
    x = concat(log1p(color), 0.25*D, 0.25*aperture*focal_px, w_0..w_{M-1})
    -> SpaceToDepth(2) -> conv3x3+ELU (width) -> depth-2 inner conv3x3+ELU
    layers, a residual add every second -> conv3x3 to 4*3M -> DepthToSpace(2)
    -> y (3M channels), and
      plane_k = relu(w_k * color + tanh(y_k) * color).
    The last conv starts at zero, so the untrained model is the linear blend;
    tanh bounds the change per plane to +-1 times the input colour."""

    def __init__(self, width=32, depth=8, diopters=(0.2, 0.8, 1.4, 2.0)):
        super().__init__()
        self.width, self.depth = width, depth
        self.diopters = tuple(float(d) for d in diopters)
        if any(b <= a for a, b in zip(self.diopters, self.diopters[1:])) or self.diopters[0] <= 0:
            raise ValueError(f"plane diopters {self.diopters} must be positive and increasing")
        m = self.num_planes
        self.inp, self.body, self.outc = interleaved_trunk(5 + m, 3 * m, width, depth)

    @property
    def num_planes(self):
        return len(self.diopters)

    @property
    def distances(self):
        return [1.0 / d for d in self.diopters]

    def blend_weights(self, diop):
        """[N, M, H, W] linear-blending weights of the planes."""
        dia, m = self.diopters, self.num_planes
        dc = torch.clamp(diop, dia[0], dia[-1])
        ws = []
        for k in range(m):
            terms = []
            if k > 0:
                terms.append((dc - dia[k]) * (-1.0 / (dia[k] - dia[k - 1])))
            if k < m - 1:
                terms.append((dc - dia[k]) * (1.0 / (dia[k + 1] - dia[k])))
            if not terms:                  # one plane: it takes everything
                ws.append(diop * 0.0 + 1.0)
                continue
            far = terms[0] if len(terms) == 1 else torch.maximum(terms[0], terms[1])
            ws.append(torch.clamp(1.0 - far, 0.0, 1.0))
        return torch.cat(ws, dim=1)

    def forward(self, color, depth, aperture, focal_px):
        diop = recip(torch.clamp(depth, min=MIN_DEPTH))
        w = self.blend_weights(diop)
        blur = diop * 0.0 + aperture * (focal_px * 0.25)   # 0.25 * blur px per diopter, as a map
        x = torch.cat([torch.log(torch.relu(color) + 1.0), diop * 0.25, blur, w], dim=1)
        y = torch.tanh(interleaved_body(x, self.inp, self.body, self.outc))
        planes = [torch.relu(w[:, k:k + 1] * color + y[:, 3 * k:3 * k + 3] * color)
                  for k in range(self.num_planes)]
        return torch.cat(planes, dim=1)


# --- Light field -----------------------------------------------------------------

class LightField(nn.Module):
    """Near-eye light-field views from the centre view's RGB-D (DeepFocus'
    light-field model, at CPU scale): an N x N grid of pinhole views over a
    square eye box (docs/frame-format.md, "Light-field files"), N = `views`.

    Inputs: color, depth, eyebox (the eye box side B, m) and focal_px (P).
    View (i, j) sits at x = (j - c) B/(N-1), y = (c - i) B/(N-1), c = (N-1)/2,
    so a pixel at depth z moves by (-(j - c) s, (c - i) s) px with
    s = P B / ((N-1) z), the disparity of one grid step.

    In graph, first a layered forward warp (DIBR without its hole fill):
      s = D * eyebox * focal_px / (N-1), D = 1/max(depth, 0.05);
      layer l = 0..L-1 (L = `layers`, l px of step disparity, l = 0 the
      farthest) holds the pixels whose s rounds to l (the last also those
      beyond): w_l = a_l - a_{l+1}, a_l = clip(64 (s - l + 0.5), 0, 1);
      each view shifts layer l by whole pixels (-(j - c) l, (c - i) l)
      (Pad + Slice: no MACs) and composites the layers far to near
      (acc = shifted [w_l color, w_l] + (1 - shifted w_l) * acc);
      warp_v = acc_color + hole_v * color, hole_v = 1 - acc_alpha: where no
      layer lands the centre view shows through.
    For N = 3 this is `fovea baseline lightfield-dibr`'s warp (both round the
    shift to whole pixels; a nearer layer wins as the z-buffer's nearer
    sample does) with another hole fill.  Then the net:
      x = concat(log1p(color), 0.25 D, 0.25 s, hole_v for every view v)
      -> SpaceToDepth(2) -> conv3x3+ELU (width) -> depth-2 inner conv3x3+ELU
      layers, a residual add every second -> conv3x3 to 4*3(N*N-1)
      -> DepthToSpace(2) -> y, and
      view_v = relu(warp_v + y_v); the centre view is the input colour.
    One output per view (3 channels, the grid in row order, named as
    view_names), so `fovea run` writes them as the layers of one EXR.
    The last conv starts at zero, so the untrained model is the layered warp
    and training only has to improve on it (holes, sub-pixel shifts)."""

    STEEP = 64.0   # a_l's slope: the layer boundary is 1/64 px of step disparity wide

    def __init__(self, width=32, depth=8, views=3, layers=8):
        super().__init__()
        if views < 3 or views % 2 == 0 or layers < 1:
            raise ValueError(f"views {views} must be odd and >= 3, layers {layers} >= 1")
        self.width, self.depth, self.views, self.layers = width, depth, views, layers
        nv = views * views - 1
        self.inp, self.body, self.outc = interleaved_trunk(5 + nv, 3 * nv, width, depth)

    @property
    def grid(self):
        """(i, j) of the views other than the centre, in the output's order."""
        c = (self.views - 1) // 2
        return [(i, j) for i in range(self.views) for j in range(self.views) if (i, j) != (c, c)]

    @property
    def view_names(self):
        return [f"v{i:02d}_{j:02d}" for i in range(self.views) for j in range(self.views)]

    def layer_stack(self, color, s):
        """[w_l color, w_l] per layer l, [N, 4, H, W] each."""
        ups = [torch.clamp((s - (l - 0.5)) * self.STEEP, 0.0, 1.0) for l in range(1, self.layers)]
        out = []
        for l in range(self.layers):
            lo = s * 0.0 + 1.0 if l == 0 else ups[l - 1]
            w = lo - ups[l] if l + 1 < self.layers else lo
            out.append(torch.cat([color * w, w], dim=1))
        return out

    @staticmethod
    def shift(x, dy, dx, m):
        """x moved by (dy, dx) whole pixels, zeros coming in; |dy|, |dx| <= m."""
        if dy == 0 and dx == 0:
            return x
        p = _Pad.apply(x, m)
        h0, w0 = m - dy, m - dx
        h1, w1 = m + dy, m + dx     # what is left after the frame, >= 0
        return p[:, :, h0:(-h1 if h1 else None), w0:(-w1 if w1 else None)]

    def warp(self, color, s):
        """([warp_v], [hole_v]) for the views of self.grid."""
        c = (self.views - 1) // 2
        stack = self.layer_stack(color, s)
        warps, holes = [], []
        for i, j in self.grid:
            acc = stack[0]
            for l in range(1, self.layers):
                sh = self.shift(stack[l], (c - i) * l, -(j - c) * l, c * l)
                acc = sh + (1.0 - sh[:, 3:4]) * acc
            hole = 1.0 - acc[:, 3:4]
            warps.append(acc[:, :3] + hole * color)
            holes.append(hole)
        return warps, holes

    def forward(self, color, depth, eyebox, focal_px):
        diop = recip(torch.clamp(depth, min=MIN_DEPTH))
        s = diop * (eyebox * (focal_px * (1.0 / (self.views - 1))))
        warps, holes = self.warp(color, s)
        x = torch.cat([torch.log(torch.relu(color) + 1.0), diop * 0.25, s * 0.25] + holes, dim=1)
        y = interleaved_body(x, self.inp, self.body, self.outc)
        out = [torch.relu(wv + y[:, 3 * k:3 * k + 3]) for k, wv in enumerate(warps)]
        mid = len(out) // 2
        return tuple(out[:mid]) + (color,) + tuple(out[mid:])


# --- construction / loading ---------------------------------------------------

def build(family, **kw):
    if family in ("rdae", "unet"):
        return DenoiseUNet(**kw)
    if family == "kpcn":
        return KernelDenoise(**kw)
    if family == "deepfocus":
        return DeepFocus(**kw)
    if family == "multifocal":
        return Multifocal(**kw)
    if family == "lightfield":
        return LightField(**kw)
    raise ValueError(f"unknown family {family!r}")


def build_zoo(name):
    family, kw = ZOO[name]
    return build(family, **kw)


def save_zoo(name, model, path=None, extra=None):
    family, kw = ZOO[name]
    blob = {"name": name, "family": family, "kwargs": kw, "state_dict": model.state_dict()}
    if extra:
        blob.update(extra)
    path = path or os.path.join(MODELS_DIR, name + ".pt")
    tmp = path + ".tmp"
    torch.save(blob, tmp)
    os.replace(tmp, path)


def load_zoo(name, path=None):
    """Rebuild the module exported as models/<name>.onnx, weights included,
    in eval mode.  Its forward computes what the ONNX model computes."""
    path = path or os.path.join(MODELS_DIR, name + ".pt")
    blob = torch.load(path, map_location="cpu")
    if isinstance(blob, dict) and "state_dict" in blob:
        model = build(blob["family"], **blob["kwargs"])
        model.load_state_dict(blob["state_dict"])
    elif isinstance(blob, dict) and "opt" in blob:  # a train.py checkpoint
        model = build_zoo(name)
        model.load_state_dict(blob["model"])
    else:                                   # a bare state_dict
        model = build_zoo(name)
        model.load_state_dict(blob)
    return model.eval()


def count_params(model):
    return sum(p.numel() for p in model.parameters())


def macs_per_pixel(model, h=256, w=256):
    """Multiply-accumulates of all Conv layers per output pixel, counted with
    forward hooks on a (h, w) frame (frame-size independent up to rounding)."""
    total = [0]

    def hook(mod, inp, out):
        k = mod.kernel_size[0] * mod.kernel_size[1]
        total[0] += out.numel() * (mod.in_channels // mod.groups) * k

    hs = [m.register_forward_hook(hook) for m in model.modules() if isinstance(m, nn.Conv2d)]
    with torch.no_grad():
        model(*example_inputs(model, h, w))
    for x in hs:
        x.remove()
    return total[0] / (h * w)


def example_inputs(model, h, w, seed=0):
    g = torch.Generator().manual_seed(seed)
    r = lambda *s: torch.rand(*s, generator=g)
    if isinstance(model, DeepFocus):
        return (r(1, 3, h, w), 0.5 + 5 * r(1, 1, h, w),
                torch.full((1, 1, 1, 1), 1.5), torch.full((1, 1, 1, 1), 0.02),
                torch.full((1, 1, 1, 1), ZOO_FOCAL_PX * w / 128))
    if isinstance(model, Multifocal):   # depths over the planes' 0.5-5 m and beyond
        return (r(1, 3, h, w) * 2, 0.3 + 8 * r(1, 1, h, w),
                torch.full((1, 1, 1, 1), 0.02), torch.full((1, 1, 1, 1), 181.5 * w / 64))
    if isinstance(model, LightField):   # the fixture's camera: step disparities 0.5-9 px at 64 px
        return (r(1, 3, h, w) * 2, 1.0 + 4 * r(1, 1, h, w),
                torch.full((1, 1, 1, 1), 0.1), torch.full((1, 1, 1, 1), 181.5 * w / 64))
    normal = r(1, 3, h, w) * 2 - 1
    ins = [r(1, 3, h, w) * 4, r(1, 3, h, w), normal, 1 + 10 * r(1, 1, h, w), r(1, 1, h, w)]
    ins += [0.1 * r(*s) for s in model.state_shapes(h, w)]
    return tuple(ins)
