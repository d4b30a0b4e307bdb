"""KernelApply: the filter of a kernel-predicting denoiser (KPCN, issue 14).

Per pixel, the network predicts the k*k weights of a k x k filter (normalised
by a Softmax over the channels beforehand) and the filter is applied to every
channel of the noisy input (demodulated radiance):

    y[c](i, j) = sum_t w[t](i, j) * x[c](clamp(i + t // k - r), clamp(j + t % k - r)),  r = (k - 1) // 2

Edge padding (a tap outside the frame reads the nearest edge pixel), so weights
that sum to one give a convex combination of real pixels up to the borders.

In training it is plain differentiable torch (`kernel_apply`); in an ONNX
export it is one node of Fovea's domain, `ai.fovea.KernelApply` with the
attribute `kernel_size`, which `fovea` imports (docs/adding-an-operator.md)
and `onnx_ref.py` interprets.  Export with `custom_opsets=CUSTOM_OPSETS`.
"""
import torch
import torch.nn.functional as F

DOMAIN = "ai.fovea"
CUSTOM_OPSETS = {DOMAIN: 1}


def kernel_apply_torch(x, w, k):
    """The definition above in torch ops: x [N,C,H,W], w [N,k*k,H,W]."""
    r = (k - 1) // 2
    n, c, h, wd = x.shape
    xp = F.pad(x, (r, r, r, r), mode="replicate")
    taps = F.unfold(xp, k).view(n, c, k * k, h, wd)  # tap t = ky * k + kx, as in the node
    return (taps * w.unsqueeze(1)).sum(dim=2)


class _KernelApplyFn(torch.autograd.Function):
    """Only for torch.onnx.export: the symbolic emits the custom-domain node."""

    @staticmethod
    def forward(ctx, x, w, k):
        return kernel_apply_torch(x, w, k)

    @staticmethod
    def symbolic(g, x, w, k):
        y = g.op(DOMAIN + "::KernelApply", x, w, kernel_size_i=int(k))
        y.setType(x.type())  # the output has x's shape and type
        return y


def kernel_apply(x, w, k):
    """y = KernelApply(x, w) with a k x k window (k odd); one node when exported."""
    if not torch.jit.is_tracing() and w.shape[1] != k * k:
        raise ValueError(f"kernel_apply: weights have {w.shape[1]} channels, kernel_size {k} needs {k * k}")
    if torch.onnx.is_in_onnx_export():
        return _KernelApplyFn.apply(x, w, k)
    return kernel_apply_torch(x, w, k)


class KernelApply(torch.nn.Module):
    """kernel_apply as a module: forward(x, weights)."""

    def __init__(self, kernel_size):
        super().__init__()
        if kernel_size < 1 or kernel_size % 2 == 0:
            raise ValueError(f"KernelApply: kernel_size {kernel_size} must be odd and positive")
        self.kernel_size = kernel_size

    def forward(self, x, w):
        return kernel_apply(x, w, self.kernel_size)
