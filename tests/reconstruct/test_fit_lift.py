"""The RGB-D fit, checkpoints/--resume, and both feature-lifting modes on tiny synthetic captures."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from log_capture import log_lines

from gautoao_core.reconstruct.config import ReconstructConfig
from gautoao_core.reconstruct.gaussians import GaussianModel
from gautoao_core.reconstruct.init import fused_cloud
from gautoao_core.reconstruct.lift import LiftInputs, ViewFeatures, lift_learning_free
from gautoao_core.reconstruct.losses import masked_psnr
from gautoao_core.reconstruct.synthetic import SPHERES
from gautoao_core.reconstruct.trainer import Fitter
from gautoao_core.reconstruct.views import render

# numba warns once per process when it finds an old TBB and falls back to another threading layer
# (an environment matter, not a fault of the code under test).
pytestmark = pytest.mark.filterwarnings("ignore:.*The TBB threading layer:numba.core.errors.NumbaWarning")


def _fit(views, splatter, iterations, tmp_path=None, stop_at=None, resume=False, **fit_opts):
    cfg = ReconstructConfig(iterations=iterations, fit={"densify": {"refine_start_iter": 20, "refine_every": 20},
                                                        "checkpoint_every": 10, **fit_opts})
    cloud = fused_cloud(views, max_points=cfg.fit.init_max_points)
    init = GaussianModel.from_cloud(cloud, cfg.fit.init_opacity, cfg.fit.sh_degree)
    f = Fitter(views, splatter, cfg, init, cloud.extent, seed=0,
               ckpt_path=None if tmp_path is None else tmp_path / "ckpt.pt")
    return init, f.run(resume=resume, stop_at=stop_at)


def test_fit_improves_held_out_views_and_keeps_the_background_transparent(tiny_views, splatter):
    train = tiny_views.subset([i for i in range(len(tiny_views)) if i % 5])
    test = tiny_views.subset([0, 5])
    init, res = _fit(train, splatter, 100, init_max_points=600)

    def score(model):
        out = render(splatter, model, test.T_E_C, test.intrinsics.K, test.width, test.height)
        return masked_psnr(out.colors.numpy(), test.rgb, test.mask), out

    p0, _ = score(init)
    p1, out = score(res.model)
    assert p1 > p0 + 2.0 and p1 > 24.0, (p0, p1)
    import cv2

    alpha = out.alphas.numpy()[..., 0]
    # Away from the mask's 1-pixel rim (partly covered pixels), the background is transparent.
    near = np.stack([cv2.dilate(m.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0 for m in test.mask])
    assert alpha[~near].mean() < 0.05 and alpha[test.mask].mean() > 0.9
    dv = test.mask & (test.depth > 0)
    assert np.abs(out.depths.numpy()[..., 0] - test.depth)[dv].mean() < 0.006
    assert res.densify_log, "densification never ran"
    assert [h["step"] for h in res.history][-1] == 100


def test_resume_continues_the_same_optimisation(tiny_views, splatter, tmp_path):
    views = tiny_views.subset([1, 2, 4, 6, 8])
    _, full = _fit(views, splatter, 40, init_max_points=300)
    _fit(views, splatter, 40, tmp_path, stop_at=30, init_max_points=300)  # "interrupted" at step 30
    _, resumed = _fit(views, splatter, 40, tmp_path, resume=True, init_max_points=300)
    assert resumed.steps == 40 and len(resumed.model) == len(full.model)
    for k, v in full.model.arrays().items():
        np.testing.assert_allclose(getattr(resumed.model, k), v, rtol=1e-4, atol=1e-5, err_msg=k)


def test_learning_free_lifting_matches_the_blending_weight_oracle(tiny_views, splatter):
    """f_g = sum_p w_gp F(p) / sum_p w_gp, with w_gp read from a one-hot render (an independent path)."""
    views = tiny_views.subset([0, 4])
    cloud = fused_cloud(views, max_points=40)
    model = GaussianModel.from_cloud(cloud, 0.6)
    n = len(model)
    rng = np.random.default_rng(0)
    h, w = views.height, views.width
    feats, seg_views = [], []
    for k in range(len(views)):
        dense = rng.normal(size=(h, w, 5)).astype(np.float32) * views.mask[k][..., None]
        seg = np.where(views.mask[k], rng.integers(0, 3, (h, w)), -1)
        emb = rng.normal(size=(3, 4)).astype(np.float32)
        feats.append(ViewFeatures(indexed={"clip_part": (seg, emb)}, dense={"dino": dense}))
        seg_views.append((seg, emb, dense))
    inputs = LiftInputs(views.T_E_C, views.intrinsics, views.mask, feats, views.names)
    got = lift_learning_free(splatter, model, inputs, crop=True)
    # Oracle: render the identity colours (N, N): channel g at pixel p is w_gp.
    num_c, num_d, den_c, den_d = np.zeros((n, 4)), np.zeros((n, 5)), np.zeros(n), np.zeros(n)
    for k in range(len(views)):
        out = render(splatter, model, views.T_E_C[k:k + 1], views.intrinsics.K, w, h, colors=torch.eye(n))
        W = out.colors.numpy()[0].reshape(-1, n)  # (P, N)
        seg, emb, dense = seg_views[k]
        F_c = np.where((seg >= 0)[..., None], emb[np.clip(seg, 0, None)], 0).reshape(-1, 4)
        valid = (seg >= 0).reshape(-1)
        num_c += W.T @ F_c
        den_c += W[valid].sum(0)
        num_d += W.T @ dense.reshape(-1, 5)
        den_d += W[(np.abs(dense).sum(-1) > 0).reshape(-1)].sum(0)
    seen = den_c > 1e-3
    assert seen.sum() > n // 2
    np.testing.assert_allclose(got.weights["clip_part"], den_c, rtol=1e-3, atol=1e-4)
    np.testing.assert_allclose(got.features["clip_part"][seen], (num_c / den_c[:, None])[seen], rtol=1e-3, atol=1e-3)
    np.testing.assert_allclose(got.features["dino"][seen], (num_d / den_d[:, None])[seen], rtol=1e-3, atol=1e-3)


def test_finer_index_maps_lift_at_their_own_resolution(tiny_views, splatter):
    """Index maps at twice the feature resolution (preprocess.mask_stride 1, feature_stride 2) are lifted
    by a render at that resolution: f_g = sum_p w_gp F(p) / sum_p w_gp over the fine pixels p, the weight
    sum counted in feature pixels (a quarter per fine pixel); the dense set stays at the feature size."""
    views = tiny_views.subset([0, 4])
    model = GaussianModel.from_cloud(fused_cloud(views, max_points=40), 0.6)
    n = len(model)
    rng = np.random.default_rng(1)
    h, w = views.height, views.width
    fine_K = views.intrinsics.scaled(2 * w, 2 * h).K
    feats, oracle = [], []
    for k in range(len(views)):
        fine_mask = np.repeat(np.repeat(views.mask[k], 2, 0), 2, 1)
        seg = np.where(fine_mask & (rng.random((2 * h, 2 * w)) < 0.7), rng.integers(0, 3, (2 * h, 2 * w)), -1)
        emb = rng.normal(size=(3, 4)).astype(np.float32)
        dense = np.ones((h, w, 2), np.float32)
        vf = ViewFeatures(indexed={"clip_part": (seg, emb)}, dense={"dino": dense}, mask_factor=2)
        feats.append(vf)
        assert vf.size == (h, w)
        assert vf.coverage("clip_part", at_masks=True).shape == (2 * h, 2 * w, 4)
        F = np.where((seg >= 0)[..., None], emb[np.clip(seg, 0, None)], 0).reshape(-1, 4)
        oracle.append((F, (seg >= 0).reshape(-1).astype(np.float64)))
    inputs = LiftInputs(views.T_E_C, views.intrinsics, views.mask, feats, views.names)
    got = lift_learning_free(splatter, model, inputs, crop=True)
    num, den, den_d = np.zeros((n, 4)), np.zeros(n), np.zeros(n)
    for k in range(len(views)):
        W = render(splatter, model, views.T_E_C[k:k + 1], fine_K, 2 * w, 2 * h, colors=torch.eye(n))
        W = W.colors.numpy()[0].reshape(-1, n)
        num += W.T @ oracle[k][0] / 4
        den += W.T @ oracle[k][1] / 4
        Wd = render(splatter, model, views.T_E_C[k:k + 1], views.intrinsics.K, w, h, colors=torch.eye(n))
        den_d += Wd.colors.numpy()[0].reshape(-1, n).sum(0)
    seen = den > 1e-3
    assert seen.sum() > n // 2
    np.testing.assert_allclose(got.weights["clip_part"], den, rtol=1e-3, atol=1e-4)
    np.testing.assert_allclose(got.features["clip_part"][seen], (num / den[:, None])[seen], rtol=1e-3, atol=1e-3)
    np.testing.assert_allclose(got.weights["dino"], den_d, rtol=1e-3, atol=1e-4)


def _cos_to_parts(features, model, part_vecs):
    """Mean cosine of each sphere's Gaussians' features to each part vector: (spheres, parts)."""
    F = features / np.maximum(np.linalg.norm(features, axis=1, keepdims=True), 1e-9)
    rows = []
    for c, r, _ in SPHERES:
        near = np.linalg.norm(model.means - np.array(c), axis=1) < r + 0.002
        rows.append((F[near] @ part_vecs.T).mean(0))
    return np.array(rows)


def test_stage_builds_reloadable_scene_with_both_lifting_modes(built_scene, tiny_run):
    from gautoao_core.query.stage import load_query_scene
    from gautoao_core.reconstruct.scene import load_fit_history, load_scene
    from gautoao_core.reconstruct.synthetic import part_features

    ctx, logs = built_scene
    scene_dir = tiny_run / "scene"
    s = load_scene(scene_dir)
    meta = s.meta
    assert "frame_00003" not in meta.frames_used and len(meta.frames_used) == 9
    assert meta.frames_excluded[0]["name"] == "frame_00003"
    assert meta.n_gaussians == len(s.model) and len(meta.T_E_C) == 9
    assert {"gautoao", "torch", "numpy"} <= set(meta.versions)
    assert meta.rasterizer is not None  # the splatter's defaults:
    assert meta.rasterizer.model_dump() == {"rasterize_mode": "antialiased", "eps2d": 0.1}
    assert {"poses", "init", "fit", "lift_learning_free", "lift_langsplat"} <= set(meta.timings_s)
    assert meta.lifting["mb_at_100k_gaussians"] < 500
    assert (scene_dir / "ckpt.pt").exists()
    hist = load_fit_history(scene_dir)  # every 10 steps, for report.html's curves
    assert [h["step"] for h in hist] == list(range(10, 81, 10))
    assert all(np.isfinite(h["loss"]) and 5 < h["psnr"] < 80 for h in hist)
    assert hist[-1]["loss"] < hist[0]["loss"]
    # Parts: sphere 0 = part 0 (head), spheres 1-2 = part 1 (stem), sphere 3 = part 2 (leaf).
    want = [0, 1, 1, 2]
    for name in ("clip_part", "langsplat_clip_part"):
        cos = _cos_to_parts(s.features[name], s.model, part_features(512, 11))
        assert list(cos.argmax(1)) == want, (name, cos)
        assert cos[np.arange(4), want].min() > (0.8 if name == "clip_part" else 0.6), (name, cos)
    dino = _cos_to_parts(s.features["dino"], s.model, part_features(16, 99))
    assert list(dino.argmax(1)) == want
    # The lead's query loader reads it.
    q, _ = load_query_scene(scene_dir)
    assert q.clip["part"].shape == (len(s.model), 512) and q.dino.shape == (len(s.model), 16)


def test_resume_of_a_finished_stage_reuses_the_checkpoint(built_scene, tiny_run, tiny_capture, registry):
    from gautoao_core.config import load_config
    from gautoao_core.pipeline import run_pipeline
    from gautoao_core.reconstruct.scene import load_scene

    before = load_scene(tiny_run / "scene").model
    cfg = load_config(data={"stages": ["reconstruct"], "capture": {"input": str(tiny_capture)},
                            "reconstruct": {"iterations": 80, "splatter": {"plugin": "cpu", "threads": 1},
                                            "fit": {"checkpoint_every": 40}, "lift": {"mode": "none"}}})
    with log_lines() as logs:
        run_pipeline(cfg, registry, tiny_run, resume=True)
    assert any("resumed the fit at step 80/80" in ln for ln in logs)
    assert any("nothing left to fit" in ln for ln in logs) and not any("last loss nan" in ln for ln in logs)
    after = load_scene(tiny_run / "scene")
    assert after.model.means.tobytes() == before.means.tobytes()
    assert len(after.features) == 0  # lift.mode none: no stale sidecar


@pytest.mark.parametrize("json_out", [True, False])
def test_eval_recon_cli_json(tiny_capture, capsys, json_out):
    import json

    from gautoao_core.cli import main

    rc = main(["eval", "recon", str(tiny_capture), *(["--json"] if json_out else []), "--every", "4", "-o",
               "reconstruct.iterations=40", "-o", "reconstruct.fit.init_max_points=500", "-o",
               "reconstruct.splatter={plugin: cpu, threads: 1}"])
    assert rc == 0
    out = capsys.readouterr().out.strip()
    if not json_out:
        assert "PSNR (masked):" in out and "bare renders over black" in out
        return
    res = json.loads(out.splitlines()[-1])
    assert res["n_test"] == 3 and res["n_train"] == 7
    assert 18 < res["psnr"] < 60 and 0 < res["depth_abs_err_m"] < 0.01
    assert 18 < res["psnr_over_black"] < 60 and res["background"].startswith("static (median of 7")
    # the regions partition the masked pixels and their error: pooled back, they give the PSNR
    reg = res["regions"]
    assert set(reg) <= {"interior", "rim_over_background", "rim_no_background"} and "interior" in reg
    assert abs(sum(r["error_share"] for r in reg.values()) - 1) < 1e-3
    n = sum(r["pixels"] for r in reg.values())
    mse = sum(r["pixels"] * 10 ** (-r["psnr"] / 10) for r in reg.values()) / n
    assert abs(10 * math.log10(1 / mse) - res["psnr"]) < 0.01
    assert res["outside_rim"]["pixels"] > 0 and 10 < res["outside_rim"]["psnr"] < 60


def test_error_regions_put_a_rim_error_on_the_rim():
    from gautoao_core.reconstruct.eval_recon import error_regions

    mask = np.zeros((1, 12, 12), bool)
    mask[0, 3:9, 3:9] = True
    gt = np.full((1, 12, 12, 3), 0.5, np.float32)
    pred = gt.copy()
    pred[0, 3, 3:9] = 0.6  # the top row of the square: rim pixels
    known = np.ones((12, 12), bool)
    known[:, :6] = False  # the background was never seen on the left half
    reg = error_regions(pred, gt, mask, known)
    assert reg["interior"]["pixels"] == 16 and reg["interior"]["error_share"] == 0
    assert reg["rim_over_background"]["pixels"] + reg["rim_no_background"]["pixels"] == 20
    assert reg["rim_no_background"]["error_share"] == pytest.approx(0.5)
    assert reg["rim_over_background"]["psnr"] == pytest.approx(10 * math.log10(1 / (0.01 * 3 / 10)), abs=1e-3)
    assert set(error_regions(pred, gt, mask, None)) == {"interior", "rim"}


def test_outside_rim_scores_the_ring_just_outside_the_mask():
    from gautoao_core.reconstruct.eval_recon import outside_rim

    mask = np.zeros((1, 12, 12), bool)
    mask[0, 3:9, 3:9] = True
    gt = np.full((1, 12, 12, 3), 0.5, np.float32)
    pred = gt.copy()
    pred[0, 2, 2:10] = 0.6  # the row just above the square: 8 of the ring's 28 pixels
    pred[0, 3:9, 3:9] = 0.0  # inside the mask: not the ring's business
    ring = outside_rim(pred, gt, mask, None)
    assert ring["pixels"] == 28
    assert ring["psnr"] == pytest.approx(10 * math.log10(1 / (0.01 * 8 / 28)), abs=1e-3)
    known = np.ones((12, 12), bool)
    known[2] = False  # the background was never seen along that row
    assert outside_rim(pred, gt, mask, known) == {"pixels": 20, "psnr": pytest.approx(10 * math.log10(1 / 1e-12), abs=1e-3)}
    assert outside_rim(pred, gt, np.zeros_like(mask), None) is None
