"""Coarse-to-fine fitting (reconstruct.fit.coarse): the coarse targets, cameras and boxes, and the
fit's switch from the coarse views to the full-size ones."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from gautoao_core.reconstruct.config import ReconstructConfig
from gautoao_core.reconstruct.gaussians import GaussianModel
from gautoao_core.reconstruct.init import fused_cloud
from gautoao_core.reconstruct.levels import Level, scale_boxes, scale_intrinsics
from gautoao_core.reconstruct.trainer import Fitter
from gautoao_core.reconstruct.views import camera_tensors, view_boxes

pytestmark = pytest.mark.filterwarnings("ignore:.*The TBB threading layer:numba.core.errors.NumbaWarning")


def _level(views) -> Level:
    _, Ks = camera_tensors(views.T_E_C, views.intrinsics.K)
    return Level(torch.from_numpy(views.rgb), torch.from_numpy(views.depth)[..., None],
                 torch.from_numpy(views.mask)[..., None].float(), Ks, view_boxes(views.mask, True, 0.25))


@pytest.mark.parametrize("f", [2, 3])
def test_coarse_targets_are_area_averages_and_depth_the_mean_of_the_masked_readings(tiny_views, f):
    full = _level(tiny_views)
    c = full.coarse(f)
    V, H, W = tiny_views.mask.shape
    h, w = H // f, W // f
    assert c.factor == f and c.rgb.shape == (V, h, w, 3) and c.mask.shape == (V, h, w, 1)
    for k in (0, 5):
        area = cv2.resize(tiny_views.rgb[k, :h * f, :w * f], (w, h), interpolation=cv2.INTER_AREA)
        assert np.allclose(c.rgb[k].numpy(), area, atol=1e-5)
        cover = cv2.resize(tiny_views.mask[k, :h * f, :w * f].astype(np.float32), (w, h), interpolation=cv2.INTER_AREA)
        assert np.allclose(c.mask[k, ..., 0].numpy(), cover, atol=1e-5)
    # depth, one block at a time: the masked pixels with a reading, nothing else
    m, d = tiny_views.mask.astype(bool), tiny_views.depth
    mixed = 0
    for k in range(V):
        for y in range(h):
            for x in range(w):
                bm, bd = m[k, y * f:(y + 1) * f, x * f:(x + 1) * f], d[k, y * f:(y + 1) * f, x * f:(x + 1) * f]
                ok = bm & (bd > 0)
                want = bd[ok].mean() if ok.any() else 0.0
                assert float(c.depth[k, y, x, 0]) == pytest.approx(want, rel=1e-5, abs=1e-7)
                mixed += int(ok.any() and not bm.all())
    assert mixed > 0  # silhouette blocks were among them


def test_a_coarse_camera_sees_a_point_where_the_fine_one_does_divided_by_the_factor():
    K = torch.tensor([[[300.0, 0.0, 160.5], [0.0, 310.0, 120.5], [0.0, 0.0, 1.0]]])
    for f in (2, 4):
        Kc = scale_intrinsics(K, f)
        for p in (torch.tensor([0.03, -0.02, 0.5]), torch.tensor([-0.1, 0.07, 0.8])):
            u = K[0] @ p
            uc = Kc[0] @ p
            # rasteriser convention: pixel u spans [u, u + 1), so coarse coordinates are fine / f
            assert torch.allclose(uc[:2] / uc[2], u[:2] / u[2] / f, atol=1e-4)
    assert torch.equal(K[0, 2], torch.tensor([0.0, 0.0, 1.0]))  # not changed in place


def test_coarse_boxes_cover_the_fine_boxes():
    rng = np.random.default_rng(0)
    W, H = 61, 47
    x0, y0 = rng.integers(0, W - 1, 50), rng.integers(0, H - 1, 50)
    boxes = np.stack([x0, y0, rng.integers(x0 + 1, W + 1), rng.integers(y0 + 1, H + 1)], 1)
    for f in (2, 3):
        w, h = W // f, H // f
        c = scale_boxes(boxes, f, w, h)
        assert (c[:, 0] >= 0).all() and (c[:, 2] <= w).all() and (c[:, 3] <= h).all()
        assert (c[:, 2] > c[:, 0]).all() and (c[:, 3] > c[:, 1]).all()
        inside = (boxes[:, 2] <= w * f) & (boxes[:, 3] <= h * f)  # boxes within the kept pixels
        assert (c[inside, 0] * f <= boxes[inside, 0]).all() and (c[inside, 2] * f >= boxes[inside, 2]).all()
        assert (c[inside, 1] * f <= boxes[inside, 1]).all() and (c[inside, 3] * f >= boxes[inside, 3]).all()


class _Recorder:
    """The cpu splatter, recording each render's size and K."""

    def __init__(self, splatter):
        self.splatter, self.calls = splatter, []

    def rasterize(self, means, quats, scales, opac, colors, vm, Ks, w, h):
        self.calls.append((w, h, Ks.clone()))
        return self.splatter.rasterize(means, quats, scales, opac, colors, vm, Ks, w, h)


def _fit(views, splatter, fit: dict, iterations: int = 40):
    cfg = ReconstructConfig(iterations=iterations, fit={"densify": {"refine_start_iter": 10, "refine_every": 10},
                                                        "init_max_points": 400, **fit})
    cloud = fused_cloud(views, max_points=cfg.fit.init_max_points)
    init = GaussianModel.from_cloud(cloud, cfg.fit.init_opacity, cfg.fit.sh_degree)
    return Fitter(views, splatter, cfg, init, cloud.extent, seed=0)


def test_the_fit_renders_the_coarse_boxes_with_scaled_cameras_then_full_size(tiny_views, splatter):
    rec = _Recorder(splatter)
    fitter = _fit(tiny_views, rec, {"coarse": {"factor": 2, "frac": 0.5}}, iterations=20)
    full, coarse = fitter.levels
    assert coarse.factor == 2 and fitter.coarse_until == 10
    order = []
    next_view = fitter._next_view

    def recorded() -> int:
        order.append(next_view())
        return order[-1]

    fitter._next_view = recorded
    fitter.run()
    assert len(rec.calls) == 20
    for step, ((w, h, K), k) in enumerate(zip(rec.calls, order, strict=True)):
        lv = coarse if step < 10 else full
        x0, y0, x1, y1 = lv.boxes[k]
        assert (w, h) == (x1 - x0, y1 - y0)
        want = lv.Ks[k].clone()
        want[0, 2] -= x0
        want[1, 2] -= y0
        assert torch.allclose(K[0], want)
    assert torch.allclose(coarse.Ks[:, :2], full.Ks[:, :2] / 2)


def test_the_coarse_fit_follows_the_torch_reference_and_fits_as_well_as_the_full_one(tiny_views, splatter):
    coarse = {"coarse": {"factor": 2, "frac": 0.5}}
    res = {fused: _fit(tiny_views, splatter, {**coarse, "fused_cpu": fused}).run() for fused in (True, False)}
    a, b = res[True].history, res[False].history
    for ha, hb in zip(a, b, strict=True):  # the fused loss on coarse targets equals the reference's
        assert ha["loss"] == pytest.approx(hb["loss"], rel=0.05)
        assert ha["psnr"] == pytest.approx(hb["psnr"], abs=0.5)
    plain = _fit(tiny_views, splatter, {}).run().history
    # the last steps run at full size in both fits: their batch PSNR is about the same
    assert a[-1]["psnr"] > plain[-1]["psnr"] - 1.5, (a[-1], plain[-1])
    assert a[-1]["loss"] < 0.8 * a[0]["loss"]


def test_factor_one_fits_every_step_at_full_size(tiny_views, splatter):
    fitter = _fit(tiny_views, splatter, {"coarse": {"factor": 1, "frac": 0.9}})
    assert len(fitter.levels) == 1 and fitter.coarse_until == 0 and fitter.level is fitter.levels[0]


def test_the_learned_unseen_background_gets_gradients_through_its_coarse_means(tiny_views, splatter):
    fitter = _fit(tiny_views, splatter, {"coarse": {"factor": 2, "frac": 1.0},
                                         "background": {"min_frames": len(tiny_views), "learn_unseen": True}})
    assert fitter.bg_unseen is not None and fitter.level.factor == 2
    k = next(i for i in range(len(tiny_views)) if fitter.level.band[i].sum() > 0)
    loss, _, _, _ = fitter._loss(k)
    loss.backward()
    g = fitter.bg_unseen.grad
    assert g is not None and float(g.abs().sum()) > 0
    # the gradient of a block mean is shared by the block's four pixels
    blocks = g[0, : g.shape[1] // 2 * 2, : g.shape[2] // 2 * 2].reshape(g.shape[1] // 2, 2, g.shape[2] // 2, 2, 3)
    assert torch.allclose(blocks, blocks[:, :1, :, :1].expand_as(blocks))
