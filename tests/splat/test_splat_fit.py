"""A small 3DGS fit: the cpu backend converges to the same quality as torch-ref."""

from __future__ import annotations

import math

import torch

from gautoao_core.registry import load_registry
from gautoao_core.splat.scenes import random_scene, ring_cameras
from gautoao_core.splat.strategy import DensifyOptions, DensifyStrategy

RES = 32


def _targets(V, K):
    gt = random_scene(150, 3, seed=0, extent=0.6, opacity=(0.6, 0.95))
    ref = load_registry().create("splatter", "torch-ref")
    with torch.no_grad():
        out = ref.rasterize(gt["means"], gt["quats"], gt["scales"], gt["opacities"], gt["colors"], V, K, RES, RES)
    return out.colors


def _init(seed=1):
    g = random_scene(150, 3, seed=seed, extent=0.6)
    return {
        "means": g["means"], "quats": g["quats"], "scales": torch.log(g["scales"]),
        "opacities": torch.logit(torch.full((150,), 0.5)), "colors": torch.logit(torch.full((150, 3), 0.5)),
    }


def _psnr(a, b):
    return -10 * math.log10(float(((a - b) ** 2).mean()))


def _fit(name, V, K, target, iters=60, strategy=None):
    splatter = load_registry().create("splatter", name)
    params = {k: torch.nn.Parameter(v.clone()) for k, v in _init().items()}
    lrs = {"means": 0.01, "quats": 0.02, "scales": 0.02, "opacities": 0.1, "colors": 0.05}
    opts = {k: torch.optim.Adam([params[k]], lr=lrs[k]) for k in params}
    state = strategy.initialize_state() if strategy else None
    bg = torch.zeros(V.shape[0], 3)
    for step in range(iters):
        p = params
        out = splatter.rasterize(p["means"], p["quats"], torch.exp(p["scales"]), torch.sigmoid(p["opacities"]),
                                 torch.sigmoid(p["colors"]), V, K, RES, RES, backgrounds=bg)
        if strategy:
            strategy.step_pre_backward(out.meta)
        loss = (out.colors - target).abs().mean()
        loss.backward()
        if strategy:
            strategy.step_post_backward(params, opts, state, step, out.meta)
        for o in opts.values():
            o.step()
            o.zero_grad()
    with torch.no_grad():
        p = params
        out = splatter.rasterize(p["means"], p["quats"], torch.exp(p["scales"]), torch.sigmoid(p["opacities"]),
                                 torch.sigmoid(p["colors"]), V, K, RES, RES)
    return _psnr(out.colors, target), params


def test_cpu_and_torch_ref_fits_reach_the_same_quality():
    V, K = ring_cameras(4, RES, RES, radius=2.0)
    target = _targets(V, K)
    init = _init()
    with torch.no_grad():
        out = load_registry().create("splatter", "cpu").rasterize(
            init["means"], init["quats"], torch.exp(init["scales"]), torch.sigmoid(init["opacities"]),
            torch.sigmoid(init["colors"]), V, K, RES, RES)
    psnr0 = _psnr(out.colors, target)
    psnr_ref, p_ref = _fit("torch-ref", V, K, target)
    psnr_cpu, p_cpu = _fit("cpu", V, K, target)
    assert psnr_ref > psnr0 + 4 and psnr_cpu > psnr0 + 4, (psnr0, psnr_ref, psnr_cpu)
    assert abs(psnr_cpu - psnr_ref) < 0.25, (psnr_ref, psnr_cpu)
    # nearly the same trajectory, not just the same end quality (float32 rounding drifts a little over 60 Adam steps)
    assert float((p_cpu["means"] - p_ref["means"]).detach().abs().mean()) < 5e-3


def test_fit_with_densification_runs_on_cpu():
    V, K = ring_cameras(4, RES, RES, radius=2.0)
    target = _targets(V, K)
    torch.manual_seed(0)
    strategy = DensifyStrategy(DensifyOptions(refine_start_iter=5, refine_every=10, reset_every=1000,
                                              grow_grad2d=2e-4), scene_scale=0.6)
    psnr, params = _fit("cpu", V, K, target, iters=31, strategy=strategy)
    assert params["means"].shape[0] != 150  # densification changed the set
    assert psnr > 14
