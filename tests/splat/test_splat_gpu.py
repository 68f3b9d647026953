"""gsplat (CUDA) against torch-ref on the same hard scenes. Skipped without a CUDA GPU and gsplat."""

from __future__ import annotations

import pytest
import torch
from _splat_cases import PARAMS, hard_scene, rel_err, render_and_grads
from gautoao_plugins.splatters import gsplat_check

pytestmark = [
    pytest.mark.gpu,
    pytest.mark.skipif(gsplat_check() is not None, reason=f"gsplat backend unusable: {gsplat_check()}"),
]


def _to(sc, dev):
    return {k: (v.to(dev) if torch.is_tensor(v) else v) for k, v in sc.items()}


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("mode", ["antialiased", "classic"])
def test_gsplat_matches_torch_ref(seed, mode):
    from gautoao_core.registry import load_registry

    reg = load_registry()
    opts = {"rasterize_mode": mode, "eps2d": 0.1 if mode == "antialiased" else 0.3}
    ref, gs = reg.create("splatter", "torch-ref", opts), reg.create("splatter", "gsplat", opts)
    d = (1, 4, 32)[seed % 3]
    sc = hard_scene(seed, d)
    out_r, g_r, meta_r = render_and_grads(ref, sc)
    out_g, g_g, meta_g = render_and_grads(gs, _to(sc, "cuda"))
    if mode == "classic":
        assert (meta_g["radii"].cpu() == meta_r["radii"]).float().mean() > 0.99
    else:  # our boxes use the unscaled opacity (gsplat may use the scaled one): never smaller
        assert (meta_g["radii"].cpu() <= meta_r["radii"]).float().mean() > 0.99
    # gsplat uses fast-math exp and its own summation order: a few pixels at the blending thresholds
    # may differ, so the forward check is on the mean and a high quantile, gradients by norm.
    for k in ("colors", "alphas"):
        err = (out_g[k].cpu() - out_r[k]).abs()
        assert float(err.mean()) < 1e-4 and float(err.flatten().quantile(0.99)) < 1e-3, k
    for k in PARAMS:
        assert rel_err(g_g[k].cpu(), g_r[k]) < 2e-2, k


def test_gsplat_large_channel_count():
    from gautoao_core.registry import load_registry

    gs = load_registry().create("splatter", "gsplat")
    sc = _to(hard_scene(1, 64), "cuda")
    out, grads, _ = render_and_grads(gs, sc)
    assert out["colors"].shape[-1] == 64 and torch.isfinite(grads["colors"]).all()
