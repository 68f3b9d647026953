"""The fused (numba) image loss equals the torch one, value and gradients, and a fit with it
follows the torch fit."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gautoao_core.reconstruct import _numba_loss as nl
from gautoao_core.reconstruct.config import ReconstructConfig
from gautoao_core.reconstruct.gaussians import GaussianModel
from gautoao_core.reconstruct.init import fused_cloud
from gautoao_core.reconstruct.losses import LossWeights, _gauss_window, image_loss, image_loss_fused, image_loss_torch
from gautoao_core.reconstruct.trainer import Fitter


def _inputs(H, W, *, band=True, bg=True, depth=True, seed=0):
    g = torch.Generator().manual_seed(seed)

    def rand(*s, grad=False):
        return torch.rand(*s, generator=g).requires_grad_(grad)

    col, alp, dep = rand(1, H, W, 3, grad=True), rand(1, H, W, 1, grad=True), rand(1, H, W, 1, grad=True)
    bgt = rand(1, H, W, 3, grad=True) if bg else None
    gt = rand(1, H, W, 3)
    m = (rand(1, H, W, 1) > 0.4).float()
    b = ((rand(1, H, W, 1) > 0.7).float() * (1 - m)) if band else None
    dgt = rand(1, H, W, 1) * (rand(1, H, W, 1) > 0.2).float() if depth else torch.zeros(1, H, W, 1)
    return (col, alp, dep, gt, m, b, bgt, dgt), [t for t in (col, alp, dep, bgt) if t is not None]


@pytest.mark.parametrize("H,W,band,bg,depth", [
    (20, 30, True, True, True), (120, 90, True, True, True),  # interior and border pixels of the blur
    (1, 1, True, True, True), (7, 3, True, True, True), (11, 12, True, True, True),  # crops narrower than the window
    (5, 40, False, False, True),  # over black, mask pixels only
    (30, 2, True, False, False),  # no valid depth: no depth term
])
def test_fused_loss_equals_the_torch_loss_and_its_gradients(H, W, band, bg, depth):
    args, wrt = _inputs(H, W, band=band, bg=bg, depth=depth)
    w = LossWeights(ssim=0.2, depth=0.3, alpha=0.2, extent=0.37)
    lt, et = image_loss_torch(*args, w)
    lf, ef = image_loss_fused(*args, w)
    # a 1x1 crop has no variance: SSIM's sxx = E[X^2] - E[X]^2 is all rounding, in either version
    assert float(lf.detach()) == pytest.approx(float(lt.detach()), rel=1e-5 if H * W > 1 else 1e-3)
    assert float(ef) == pytest.approx(float(et), rel=1e-5)
    gt_ = torch.autograd.grad(lt, wrt, allow_unused=True, materialize_grads=True)
    gf = torch.autograd.grad(lf, wrt, allow_unused=True, materialize_grads=True)
    for a, b in zip(gt_, gf, strict=True):
        assert a.shape == b.shape
        scale = float(a.abs().max()) + 1e-12
        assert float((a - b).abs().max()) <= 1e-4 * scale
    if not depth:
        assert float(gf[2].abs().max()) == 0.0


@pytest.mark.parametrize("ssim,depth,alpha", [(0.0, 0.2, 0.2), (1.0, 0.0, 0.0), (0.2, 0.0, 0.5)])
def test_fused_loss_follows_each_weight(ssim, depth, alpha):
    args, wrt = _inputs(16, 24, seed=1)
    w = LossWeights(ssim=ssim, depth=depth, alpha=alpha, extent=1.0)
    lt, _ = image_loss_torch(*args, w)
    lf, _ = image_loss_fused(*args, w)
    assert float(lf.detach()) == pytest.approx(float(lt.detach()), rel=1e-5)
    ga = torch.autograd.grad(lt, wrt, allow_unused=True, materialize_grads=True)
    gb = torch.autograd.grad(lf, wrt, allow_unused=True, materialize_grads=True)
    for a, b in zip(ga, gb, strict=True):
        assert float((a - b).abs().max()) <= 1e-4 * (float(a.abs().max()) + 1e-12)


def test_fused_loss_scales_its_gradient_by_the_incoming_one():
    args, wrt = _inputs(10, 14, seed=2)
    w = LossWeights(0.2, 0.2, 0.2, 1.0)
    (g1,) = torch.autograd.grad(image_loss_fused(*args, w)[0], wrt[:1])
    (g3,) = torch.autograd.grad(3.0 * image_loss_fused(*args, w)[0], wrt[:1])
    assert torch.allclose(g3, 3.0 * g1, rtol=1e-6, atol=0)


@pytest.mark.parametrize("H,W", [(1, 1), (4, 9), (13, 12), (40, 33)])
def test_the_blur_matches_torch_and_its_transpose_is_its_adjoint(H, W):
    from gautoao_core.reconstruct.losses import _blur

    rng = np.random.default_rng(H * 100 + W)
    x = rng.random((3, H, W), dtype=np.float32)
    y = rng.random((3, H, W), dtype=np.float32)
    taps = nl.gauss_taps()
    assert np.allclose(taps, _gauss_window().numpy(), atol=1e-7)
    gx, gty = np.empty_like(x), np.empty_like(y)
    nl.blur(x, np.empty_like(x), gx, taps)
    nl.blur_T(y, np.empty_like(y), gty, taps)
    ref = _blur(torch.from_numpy(x)[None]).numpy()[0]
    assert np.allclose(gx, ref, atol=1e-6)
    # <G x, y> = <x, G^T y>: the border rows and columns carry the weights the padding folded in
    assert float((gx * y).sum()) == pytest.approx(float((x * gty).sum()), rel=1e-5)
    if min(H, W) > 1:  # and G^T is not G: replicate padding is not symmetric at the edges
        gy = np.empty_like(y)
        nl.blur(y, np.empty_like(y), gy, taps)
        assert not np.allclose(gty, gy, atol=1e-4)


def test_image_loss_picks_the_torch_loss_when_asked_and_for_batches():
    args, _ = _inputs(8, 8, seed=3)
    w = LossWeights(0.2, 0.2, 0.2, 1.0)
    calls = []

    def stats():
        calls.append(1)
        return None

    fused, _ = image_loss(*args, w, fused=True, ssim_stats=stats)
    assert not calls  # the fused path never asks for the torch SSIM statistics
    plain, _ = image_loss(*args, w, fused=False, ssim_stats=stats)
    assert calls == [1]
    assert fused.grad_fn is not None and type(fused.grad_fn).__name__.startswith("_FusedImageLoss")
    assert type(plain.grad_fn).__name__ != type(fused.grad_fn).__name__
    with pytest.raises(ValueError, match="one view"):
        image_loss_fused(*(torch.cat([a, a]) if a is not None else None for a in args), w)


def test_a_fit_with_the_fused_loss_follows_the_torch_fit(tiny_views, splatter):
    res = {}
    for fused in (True, False):
        cfg = ReconstructConfig(iterations=40, fit={"densify": {"refine_start_iter": 10, "refine_every": 10},
                                                    "init_max_points": 400, "fused_cpu": fused})
        cloud = fused_cloud(tiny_views, max_points=cfg.fit.init_max_points)
        init = GaussianModel.from_cloud(cloud, cfg.fit.init_opacity, cfg.fit.sh_degree)
        res[fused] = Fitter(tiny_views, splatter, cfg, init, cloud.extent, seed=0).run()
    a, b = res[True].history, res[False].history
    assert [h["step"] for h in a] == [h["step"] for h in b]
    # float rounding differs, so the two drift apart a little; the losses stay within a few per cent
    for ha, hb in zip(a, b, strict=True):
        assert ha["loss"] == pytest.approx(hb["loss"], rel=0.05)
        assert ha["psnr"] == pytest.approx(hb["psnr"], abs=0.5)
    assert a[-1]["loss"] < 0.8 * a[0]["loss"]  # and it fits
