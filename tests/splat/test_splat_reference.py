"""The torch-ref oracle itself: projection against an independent float64 numpy computation, and
the tile rasteriser against a brute-force per-pixel loop over *all* Gaussians (no tiles, no boxes)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _splat_cases import NEAR, H, W, hard_scene

from gautoao_core.splat.projection import project
from gautoao_core.splat.render import rasterize


def _rot(q):
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _project_np(mean, q, s, view, K, w, h):
    """EWA projection of one Gaussian in float64, written out from the formulas."""
    pc = view[:3, :3] @ mean + view[:3, 3]
    x, y, z = pc
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    lim_x = (w - cx) / fx + 0.3 * 0.5 * w / fx, cx / fx + 0.3 * 0.5 * w / fx
    lim_y = (h - cy) / fy + 0.3 * 0.5 * h / fy, cy / fy + 0.3 * 0.5 * h / fy
    tx = z * min(lim_x[0], max(-lim_x[1], x / z))
    ty = z * min(lim_y[0], max(-lim_y[1], y / z))
    J = np.array([[fx / z, 0, -fx * tx / z**2], [0, fy / z, -fy * ty / z**2]])
    Rm = _rot(q) @ np.diag(s)
    cov = J @ view[:3, :3] @ Rm @ Rm.T @ view[:3, :3].T @ J.T + 0.3 * np.eye(2)
    return np.array([fx * x / z + cx, fy * y / z + cy]), np.linalg.inv(cov), cov, z


def test_projection_matches_float64_formulas():
    sc = hard_scene(7, 3)
    proj = project(sc["means"], sc["quats"], sc["scales"], sc["opacities"], sc["viewmats"], sc["Ks"], W, H,
                   near_plane=NEAR, far_plane=50.0)
    checked = 0
    for c in range(2):
        for g in range(sc["means"].shape[0]):
            args = [t.double().numpy() for t in (sc["means"][g], sc["quats"][g], sc["scales"][g],
                                                 sc["viewmats"][c], sc["Ks"][c])]
            m2, conic, cov, z = _project_np(*args, W, H)
            o = float(sc["opacities"][g])
            assert abs(float(proj.depths[c, g]) - z) < 1e-5
            if not (NEAR <= z <= 50.0) or o < 1 / 255:
                assert (proj.radii[c, g] == 0).all()
                continue
            ext = min(3.33, np.sqrt(2 * np.log(o * 255)))
            r = np.ceil(ext * np.sqrt(np.diag(cov)))
            on_screen = (m2[0] + r[0] > 0) and (m2[0] - r[0] < W) and (m2[1] + r[1] > 0) and (m2[1] - r[1] < H)
            if not on_screen:
                assert (proj.radii[c, g] == 0).all()
                continue
            np.testing.assert_allclose(proj.means2d[c, g].double().numpy(), m2, rtol=1e-4, atol=1e-3)
            np.testing.assert_allclose(proj.conics[c, g].double().numpy(), [conic[0, 0], conic[0, 1], conic[1, 1]],
                                       rtol=2e-3, atol=1e-6 * np.abs(conic).max())
            assert np.abs(proj.radii[c, g].numpy() - r).max() <= 1  # ceil may flip on float32 rounding
            checked += 1
    assert checked > 100


def _brute_force(sc):
    """Per pixel, every projected Gaussian in depth order, gsplat's blending rules, float64."""
    proj = project(sc["means"], sc["quats"], sc["scales"], sc["opacities"], sc["viewmats"], sc["Ks"], W, H,
                   near_plane=NEAR, far_plane=50.0)
    m2, con, dep = proj.means2d.double().numpy(), proj.conics.double().numpy(), proj.depths.double().numpy()
    op, col, vis = sc["opacities"].double().numpy(), sc["colors"].double().numpy(), proj.visible.numpy()
    C, D = 2, col.shape[1]
    img, alp = np.zeros((C, H, W, D)), np.zeros((C, H, W))
    for c in range(C):
        order = [g for g in np.argsort(dep[c], kind="stable") if vis[c, g]]
        for py in range(H):
            for px in range(W):
                T, acc = 1.0, np.zeros(D)
                for g in order:
                    dx, dy = m2[c, g, 0] - px - 0.5, m2[c, g, 1] - py - 0.5
                    sig = 0.5 * (con[c, g, 0] * dx * dx + con[c, g, 2] * dy * dy) + con[c, g, 1] * dx * dy
                    a = min(0.999, op[g] * np.exp(-sig))
                    if sig < 0 or a < 1 / 255:
                        continue
                    if T * (1 - a) <= 1e-4:
                        break
                    acc += a * T * col[g]
                    T *= 1 - a
                img[c, py, px], alp[c, py, px] = acc, 1 - T
    return img, alp


@pytest.mark.parametrize("seed", [3, 11])
def test_tile_rasteriser_equals_brute_force(seed):
    sc = hard_scene(seed, 2, n=60)
    img, alp = _brute_force(sc)
    for backend in ("torch-ref", "cpu"):
        out = rasterize(sc["means"], sc["quats"], sc["scales"], sc["opacities"], sc["colors"], sc["viewmats"],
                        sc["Ks"], W, H, near_plane=NEAR, far_plane=50.0, backend=backend,
                        rasterize_mode="classic", eps2d=0.3)  # what the brute force computes
        assert np.abs(out.colors.detach().double().numpy() - img).max() < 1e-4, backend
        assert np.abs(out.alphas[..., 0].detach().double().numpy() - alp).max() < 1e-4, backend


def test_background_depth_and_alpha_semantics():
    sc = hard_scene(5, 3)
    bg = torch.tensor([[0.2, 0.5, 0.9], [1.0, 0.0, 0.3]])
    a = rasterize(sc["means"], sc["quats"], sc["scales"], sc["opacities"], sc["colors"], sc["viewmats"], sc["Ks"],
                  W, H, near_plane=NEAR, backend="cpu")
    b = rasterize(sc["means"], sc["quats"], sc["scales"], sc["opacities"], sc["colors"], sc["viewmats"], sc["Ks"],
                  W, H, near_plane=NEAR, backgrounds=bg, backend="cpu")
    torch.testing.assert_close(b.colors, a.colors + (1 - a.alphas) * bg[:, None, None, :])
    assert ((a.alphas >= 0) & (a.alphas < 1)).all()
    empty = a.alphas[..., 0] == 0
    assert (a.depths[..., 0][empty] == 0).all()
    lit = a.alphas[..., 0] > 0.5
    d = a.depths[..., 0][lit]
    assert (d > NEAR).all() and (d < 4.0).all()  # expected depth lies within the scene's depth range


def test_means2d_receives_gradient_and_meta_contract():
    sc = hard_scene(2, 4)
    p = {k: sc[k].clone().requires_grad_(True) for k in ("means", "colors")}
    out = rasterize(p["means"], sc["quats"], sc["scales"], sc["opacities"], p["colors"], sc["viewmats"], sc["Ks"],
                    W, H, near_plane=NEAR, backend="cpu")
    m = out.meta
    m["means2d"].retain_grad()
    out.colors.sum().backward()
    N = sc["means"].shape[0]
    assert m["means2d"].shape == (2, N, 2) and m["means2d"].grad is not None
    assert m["radii"].shape == (2, N, 2) and m["radii"].dtype == torch.int32
    assert m["visible"].shape == (2, N) and m["visible"].dtype == torch.bool
    assert m["depths"].shape == (2, N)
    assert (m["width"], m["height"], m["n_cameras"]) == (W, H, 2)
    # culled Gaussians get no gradient, visible ones do
    g = m["means2d"].grad.norm(dim=-1)
    assert (g[~m["visible"]] == 0).all() and (g[m["visible"]] > 0).any()
    assert torch.isfinite(p["means"].grad).all()
