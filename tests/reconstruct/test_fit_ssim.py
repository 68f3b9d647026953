"""The fit keeps the SSIM statistics of its targets per view: same loss, same fit."""

from __future__ import annotations

import math

import numpy as np
import torch

import gautoao_core.reconstruct.trainer as trainer_module
from gautoao_core.reconstruct.config import ReconstructConfig
from gautoao_core.reconstruct.gaussians import GaussianModel
from gautoao_core.reconstruct.init import fused_cloud
from gautoao_core.reconstruct.losses import ssim_map, ssim_target_stats
from gautoao_core.reconstruct.trainer import Fitter


def test_ssim_with_kept_target_stats_equals_the_full_computation():
    g = torch.Generator().manual_seed(0)
    a = torch.rand(1, 20, 30, 3, generator=g, requires_grad=True)
    b = torch.rand(1, 20, 30, 3, generator=g)
    full = ssim_map(a, b)
    kept = ssim_map(a, b, ssim_target_stats(b))
    assert torch.equal(full, kept)
    (ga,) = torch.autograd.grad(full.sum(), a)
    (gk,) = torch.autograd.grad(ssim_map(a, b, ssim_target_stats(b)).sum(), a)
    assert torch.equal(ga, gk)
    # and it is SSIM: 1 for identical images, lower for different ones
    assert torch.allclose(ssim_map(b, b), torch.ones_like(full), atol=1e-5)
    assert float(full.detach().mean()) < 0.5


def _fit(views, splatter, steps=30):
    cfg = ReconstructConfig(iterations=steps, fit={"densify": {"refine_start_iter": 10, "refine_every": 10}, "init_max_points": 400,
                                                   "fused_cpu": False})  # the kept stats serve the torch loss
    cloud = fused_cloud(views, max_points=cfg.fit.init_max_points)
    init = GaussianModel.from_cloud(cloud, cfg.fit.init_opacity, cfg.fit.sh_degree)
    fitter = Fitter(views, splatter, cfg, init, cloud.extent, seed=0)
    return fitter, fitter.run()


def test_kept_ssim_stats_leave_the_fit_unchanged_and_respect_the_budget(tiny_views, splatter, monkeypatch):
    kept, res = _fit(tiny_views, splatter)
    assert len(kept._ssim_targets) == len(tiny_views)  # every view came up and was kept
    monkeypatch.setattr(trainer_module, "SSIM_CACHE_BYTES", 0)
    none, res0 = _fit(tiny_views, splatter)
    assert not none._ssim_targets
    for k, v in res.model.arrays().items():
        assert np.array_equal(v, res0.model.arrays()[k]), k
    # the batch PSNR is only computed for the logged steps, and it is there for every one of them
    assert [h["step"] for h in res.history] == [10, 20, 30]
    assert all(math.isfinite(h["psnr"]) and h["psnr"] > 5 for h in res.history)
