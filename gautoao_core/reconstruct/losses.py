"""The fit's image loss: L1 + SSIM on the compared pixels, depth L1, alpha loss; in torch, and the
same in one numba pass with a hand-written gradient; and the masked PSNR the fit is measured by.

The loss of one cropped view, all images (1, H, W, C):

* ``pred = colors + (1 - alphas) * bg`` (``bg`` None: ``pred = colors``, a render over black);
* compared pixels ``r = mask + band`` (``band`` None: the mask);
* ``(1 - w_ssim) * sum(|pred - gt| r) / (3 sum r) + w_ssim * sum((1 - SSIM(pred r, gt r)) r) / (3 sum r)``;
* ``+ w_depth * sum(|depths - gt_depth| dv) / sum(dv) / extent`` over ``dv = mask * (gt_depth > 0)``;
* ``+ w_alpha * mean(|alphas - mask| (1 - band))``.

:func:`image_loss_torch` writes this with torch ops (autograd differentiates it; it runs on any
device). :func:`image_loss_fused` computes it and its gradient in :mod:`._numba_loss` (CPU tensors):
on the 2-core VM the torch version's per-pixel ops and their backward cost about as much as the
rasteriser. :func:`image_loss` picks the fused one for CPU tensors unless told not to; the parity
tests hold the two together.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import GautoaoError


@dataclass(frozen=True)
class LossWeights:
    """Weights of the image loss terms (``reconstruct.fit``) and the object's extent (m), the
    depth term's unit."""

    ssim: float
    depth: float
    alpha: float
    extent: float


# ----------------------------------------------------------------------------- SSIM in torch
def _gauss_window(size: int = 11, sigma: float = 1.5):
    import torch

    x = torch.arange(size, dtype=torch.float32) - size // 2
    g = torch.exp(-(x * x) / (2 * sigma * sigma))
    return g / g.sum()


def _blur(t: Any) -> Any:
    """11-tap Gaussian blur (sigma 1.5) of (C, ch, H, W), separable, replicated borders."""
    import torch.nn.functional as F

    ch = t.shape[1]
    g = _gauss_window().to(t)
    kx = g.view(1, 1, 1, -1).repeat(ch, 1, 1, 1)
    ky = g.view(1, 1, -1, 1).repeat(ch, 1, 1, 1)
    t = F.conv2d(F.pad(t, (5, 5, 0, 0), mode="replicate"), kx, groups=ch)
    return F.conv2d(F.pad(t, (0, 0, 5, 5), mode="replicate"), ky, groups=ch)


def ssim_target_stats(b: Any) -> tuple[Any, Any]:
    """The local mean and mean square of a target image (C, H, W, 3) that :func:`ssim_map` needs;
    a fit compares each view with the same target again and again, so it keeps these."""
    y = b.permute(0, 3, 1, 2)
    return _blur(y), _blur(y * y)


def ssim_map(a: Any, b: Any, b_stats: tuple[Any, Any] | None = None) -> Any:
    """SSIM per pixel of (C, H, W, 3) images in [0, 1] (11x11 Gaussian window, sigma 1.5).
    ``b_stats``: :func:`ssim_target_stats` of ``b``, when already known."""
    x, y = a.permute(0, 3, 1, 2), b.permute(0, 3, 1, 2)
    my, myy = ssim_target_stats(b) if b_stats is None else b_stats
    mx = _blur(x)
    sxx = _blur(x * x) - mx * mx
    syy = myy - my * my
    sxy = _blur(x * y) - mx * my
    c1, c2 = 0.01 ** 2, 0.03 ** 2
    s = ((2 * mx * my + c1) * (2 * sxy + c2)) / ((mx * mx + my * my + c1) * (sxx + syy + c2))
    return s.permute(0, 2, 3, 1)


# ----------------------------------------------------------------------------- the loss
def image_loss_torch(colors: Any, alphas: Any, depths: Any, gt: Any, mask: Any, band: Any, bg: Any, gt_depth: Any,
                     w: LossWeights, ssim_stats: tuple[Any, Any] | None = None) -> tuple[Any, Any]:
    """(loss, mean squared error of the clamped prediction over the mask's pixels) of one view (see
    the module docstring). ``ssim_stats``: :func:`ssim_target_stats` of ``gt * r``, when kept."""
    import torch

    pred = colors if bg is None else colors + (1 - alphas) * bg
    r = mask if band is None else mask + band
    rsum = r.sum().clamp_min(1.0)
    loss = (1 - w.ssim) * ((pred - gt).abs() * r).sum() / (3 * rsum)
    if w.ssim > 0:
        s = ssim_map(pred * r, gt * r, ssim_stats)
        loss = loss + w.ssim * (((1 - s) * r).sum() / (3 * rsum))
    if w.depth > 0:
        dv = mask * (gt_depth > 0).float()
        if float(dv.sum()) > 0:
            loss = loss + w.depth * ((depths - gt_depth).abs() * dv).sum() / dv.sum().clamp_min(1.0) / w.extent
    if w.alpha > 0:
        a_err = (alphas - mask).abs()
        loss = loss + w.alpha * (a_err.mean() if band is None else (a_err * (1 - band)).mean())
    with torch.no_grad():
        mse = (((pred.clamp(0, 1) - gt) ** 2) * mask).sum() / (3 * mask.sum().clamp_min(1.0))
    return loss, mse


def _np(t: Any) -> np.ndarray:
    """A CPU tensor as a contiguous float32 array for the numba kernels (a copy only when needed)."""
    return np.ascontiguousarray(t.detach().numpy(), dtype=np.float32)


_FN = None


def _function():
    import torch

    from . import _numba_loss as k

    class _FusedImageLoss(torch.autograd.Function):
        @staticmethod
        def forward(ctx, colors, alphas, depths, bg, gt, mask, band, gt_depth, w):
            H, W = mask.shape[1], mask.shape[2]
            col, alp, dep = _np(colors[0]), _np(alphas[0, ..., 0]), _np(depths[0, ..., 0])
            bg_a = _np(bg[0]) if bg is not None else np.zeros((0, 0, 3), np.float32)
            band_a = _np(band[0, ..., 0]) if band is not None else np.zeros((0, 0), np.float32)
            g_col, g_bg = np.zeros((H, W, 3), np.float32), np.zeros((H, W, 3), np.float32)
            g_alp, g_dep = np.zeros((H, W), np.float32), np.zeros((H, W), np.float32)
            loss, sq, msum = k.image_loss(col, alp, dep, _np(gt[0]), _np(mask[0, ..., 0]), band_a, bg_a,
                                          _np(gt_depth[0, ..., 0]), k._TAPS, float(w.ssim), float(w.depth),
                                          float(w.alpha), float(w.extent), g_col, g_alp, g_dep, g_bg)
            ctx.grads = (g_col, g_alp, g_dep, g_bg if bg is not None else None)
            ctx.shapes = (colors.shape, alphas.shape, depths.shape, None if bg is None else bg.shape)
            mse = torch.tensor(sq / (3.0 * max(msum, 1.0)), dtype=torch.float32)
            ctx.mark_non_differentiable(mse)
            return torch.tensor(loss, dtype=colors.dtype), mse

        @staticmethod
        def backward(ctx, g_loss, _g_mse):
            outs = []
            for g, shape in zip(ctx.grads, ctx.shapes, strict=True):
                outs.append(None if g is None else (g_loss * torch.from_numpy(g)).reshape(shape))
            return (*outs, None, None, None, None, None)

    return _FusedImageLoss


def image_loss_fused(colors: Any, alphas: Any, depths: Any, gt: Any, mask: Any, band: Any, bg: Any, gt_depth: Any,
                     w: LossWeights) -> tuple[Any, Any]:
    """:func:`image_loss_torch` (same arguments but ``ssim_stats``, same results up to float rounding)
    computed with its gradient by :func:`._numba_loss.image_loss`. CPU tensors, batch of one view."""
    global _FN
    if colors.shape[0] != 1:
        raise ValueError(f"the fused image loss takes one view at a time, got {colors.shape[0]}")
    if _FN is None:
        _FN = _function()
    return _FN.apply(colors, alphas, depths, bg, gt, mask, band, gt_depth, w)


def image_loss(colors: Any, alphas: Any, depths: Any, gt: Any, mask: Any, band: Any, bg: Any, gt_depth: Any,
               w: LossWeights, *, fused: bool = True, ssim_stats: Any = None) -> tuple[Any, Any]:
    """The fused loss for one view on the CPU when ``fused``, else the torch one (``ssim_stats`` is
    only used there; it may be a callable returning them, so that the fused path never computes them)."""
    if fused and colors.device.type == "cpu" and colors.shape[0] == 1:
        return image_loss_fused(colors, alphas, depths, gt, mask, band, bg, gt_depth, w)
    stats = ssim_stats() if callable(ssim_stats) and w.ssim > 0 else ssim_stats
    return image_loss_torch(colors, alphas, depths, gt, mask, band, bg, gt_depth, w, stats)


def masked_psnr(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray) -> float:
    """PSNR (dB) over the mask's pixels of float images in [0, 1]: pred/gt (..., H, W, 3), mask (..., H, W)."""
    m = mask.astype(bool)
    if not m.any():
        raise GautoaoError("masked PSNR of an empty mask")
    mse = float(np.mean((np.clip(pred, 0, 1)[m] - gt[m]) ** 2))
    return float(10 * np.log10(1.0 / max(mse, 1e-12)))
