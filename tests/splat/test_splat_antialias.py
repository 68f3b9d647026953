"""The antialiased rasterisation mode (the splatters' default): the opacity scale against the
covariances it is defined by, what it preserves, and the cpu backend against torch-ref in both
modes."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from _splat_cases import NEAR, PARAMS, H, W, hard_scene, rel_err, render_and_grads

from gautoao_core.registry import load_registry
from gautoao_core.splat.projection import antialias, project
from gautoao_core.splat.scenes import intrinsics


def _cov2d(proj) -> np.ndarray:
    """(C, N, 2, 2) float64 covariances from a projection's conics."""
    a, b, c = proj.conics.detach().double().unbind(-1)
    conic = torch.stack([torch.stack([a, b], -1), torch.stack([b, c], -1)], -2).numpy()
    return np.linalg.inv(conic)


def test_opacity_scale_is_the_determinant_ratio():
    """sqrt(det(S) / det(S + eps I)), S from an undilated projection of the same Gaussians."""
    sc = hard_scene(3, 1)
    args = (sc["means"], sc["quats"], sc["scales"].clamp_min(1e-3), sc["opacities"], sc["viewmats"], sc["Ks"], W, H)
    eps = 0.1
    bare = project(*args, near_plane=NEAR, far_plane=50.0, eps2d=0.0)
    dilated = project(*args, near_plane=NEAR, far_plane=50.0, eps2d=eps)
    ok = (bare.visible & dilated.visible).numpy()
    S = _cov2d(bare)[ok]
    want = np.sqrt(np.linalg.det(S) / np.linalg.det(S + eps * np.eye(2)))
    got = (antialias(dilated, eps).opacities / dilated.opacities).detach().double().numpy()[ok]
    assert ok.sum() > 50
    assert want.min() < 0.5 < want.max()  # from sub-pixel Gaussians (strongly scaled) to large ones
    # float32 conics: for sub-pixel Gaussians the ratio is a small difference of terms near 1, so
    # its absolute error is ~1e-7 and that of its square root up to ~1e-4 (an opacity error no
    # render can show)
    np.testing.assert_allclose(got, want, rtol=2e-4, atol=1e-4)


@pytest.mark.parametrize("backend", ["torch-ref", "cpu"])
def test_antialiased_footprint_keeps_its_mass_under_the_low_pass(backend):
    """A Gaussian's summed alpha (its footprint's integral) does not depend on eps2d in the
    antialiased mode; in the classic mode the low-pass adds to it (the blur that mode bakes in)."""
    reg = load_registry()
    K = intrinsics(64, 64)[None]
    view = torch.eye(4)[None]
    sigma_px = 1.0
    z = 2.0
    s = sigma_px * z / float(K[0, 0, 0])
    args = (torch.tensor([[0.0, 0.0, z]]), torch.tensor([[1.0, 0, 0, 0]]), torch.full((1, 3), s),
            torch.tensor([0.9]), torch.ones(1, 1), view, K, 64, 64)

    def mass(mode: str, eps: float) -> float:
        splatter = reg.create("splatter", backend, {"rasterize_mode": mode, "eps2d": eps})
        return float(splatter.rasterize(*args).alphas.sum())

    # One Gaussian: alpha = o G at every pixel (no blending), so the summed alpha is o times the
    # sampled footprint, within 1 % of its integral here (the 1/255 cut-off drops the far tail).
    exact = 0.9 * 2 * math.pi * sigma_px ** 2
    for eps in (0.1, 0.3, 0.5):
        assert mass("antialiased", eps) == pytest.approx(exact, rel=0.015)
    assert mass("classic", 1.0) > 1.6 * mass("classic", 0.1)  # (1 + 1.0) / (1 + 0.1) = 1.8


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("mode", ["classic", "antialiased"])
def test_cpu_matches_torch_ref_in_both_modes(seed, mode):
    reg = load_registry()
    opts = {"rasterize_mode": mode, "eps2d": 0.3 if mode == "classic" else 0.1}
    ref, cpu = reg.create("splatter", "torch-ref", opts), reg.create("splatter", "cpu", opts)
    sc = hard_scene(100 + seed, 3)
    out_r, g_r, _ = render_and_grads(ref, sc)
    out_c, g_c, _ = render_and_grads(cpu, sc)
    for k in ("colors", "depths", "alphas"):
        assert float((out_c[k] - out_r[k]).abs().max()) <= 1e-4, k
    for k in PARAMS + ("means2d",):
        assert rel_err(g_c[k], g_r[k]) <= 1e-3, k


def test_modes_differ_and_unknown_mode_is_refused():
    reg = load_registry()
    sc = hard_scene(5, 3)
    a = render_and_grads(reg.create("splatter", "cpu", {"rasterize_mode": "antialiased", "eps2d": 0.3}), sc)[0]
    c = render_and_grads(reg.create("splatter", "cpu", {"rasterize_mode": "classic", "eps2d": 0.3}), sc)[0]
    assert float((a["alphas"] - c["alphas"]).abs().max()) > 1e-2
    assert float(a["alphas"].sum()) < float(c["alphas"].sum())  # the scale is at most 1
    with pytest.raises(Exception, match="rasterize_mode"):
        reg.create("splatter", "cpu", {"rasterize_mode": "mip"})
