"""The fit's background 'static': the scene behind the object, estimated from the frames, completes edge pixels."""

from __future__ import annotations

import numpy as np
import pytest

from gautoao_core.reconstruct.background import StaticBackground
from gautoao_core.reconstruct.config import ReconstructConfig
from gautoao_core.reconstruct.gaussians import GaussianModel
from gautoao_core.reconstruct.init import fused_cloud
from gautoao_core.reconstruct.losses import masked_psnr
from gautoao_core.reconstruct.trainer import Fitter
from gautoao_core.reconstruct.views import dilate_masks, render

pytestmark = pytest.mark.filterwarnings("ignore:.*The TBB threading layer:numba.core.errors.NumbaWarning")


def _static_scene(rng, V, H, W):
    """A textured scene seen by a static camera in V frames: (scene (H, W, 3), frames (V, H, W, 3) with noise)."""
    scene = rng.uniform(0, 1, (H, W, 3)).astype(np.float32)
    return scene, np.repeat(scene[None], V, 0) + rng.normal(0, 0.01, (V, H, W, 3)).astype(np.float32)


def test_static_background_is_the_scene_where_it_was_seen_and_unknown_where_never():
    rng = np.random.default_rng(0)
    V, H, W = 12, 30, 44
    scene, rgb = _static_scene(rng, V, H, W)
    mask = np.zeros((V, H, W), bool)
    for k in range(V):  # an object sweeping across the image, and a part that never moves
        x = 2 + 3 * k
        mask[k, 10:20, x:x + 6] = True
        rgb[k, 10:20, x:x + 6] = rng.uniform(0, 1, (10, 6, 3))
        mask[k, 0:6, 0:6] = True
        rgb[k, 0:6, 0:6] = rng.uniform(0, 1, (6, 6, 3))
    bg = StaticBackground.estimate(rgb, mask, clearance_px=1)
    assert not bg.valid[0:6, 0:6].any(), "a pixel the object always covers has no background"
    assert bg.valid[10:20, 10:30].all(), "the swept pixels are clear in most frames"
    assert np.abs(bg.rgb[bg.valid] - scene[bg.valid]).max() < 0.03
    # Compositing: an opaque render stays; a transparent one shows the background where known.
    colors = np.zeros((H, W, 3), np.float32)
    out = bg.composite(colors, np.zeros((H, W, 1), np.float32))
    assert np.allclose(out[bg.valid], bg.rgb[bg.valid]) and np.all(out[~bg.valid] == 0)
    assert np.all(bg.composite(colors + 0.5, np.ones((H, W, 1), np.float32)) == 0.5)

    # A camera that moved: the scene behind differs from frame to frame, so it is no background.
    moving = rng.uniform(0, 1, (V, H, W, 3)).astype(np.float32)
    assert not StaticBackground.estimate(moving, mask, clearance_px=1).valid.any()
    assert bg.static and bg.agreement > 0.95


def test_a_pixel_clear_in_only_a_few_frames_gets_a_background_from_those():
    """Pixels next to the object are covered in most frames; their few clear frames are enough."""
    rng = np.random.default_rng(2)
    V, H, W = 20, 16, 16
    scene, rgb = _static_scene(rng, V, H, W)
    mask = np.zeros((V, H, W), bool)
    mask[:, 4:12, 4:12] = True
    rgb[:, 4:12, 4:12] = rng.uniform(0, 1, (V, 8, 8, 3))
    mask[:17, 4:12, 12:15] = True  # this strip is covered in 17 of 20 frames: clear in 3
    rgb[:17, 4:12, 12:15] = rng.uniform(0, 1, (17, 8, 3, 3))
    few = StaticBackground.estimate(rgb, mask, clearance_px=0, min_frames=3)
    assert few.valid[4:12, 12:15].all()
    assert np.abs(few.rgb[4:12, 12:15] - scene[4:12, 12:15]).max() < 0.05
    assert not few.valid[4:12, 4:12].any(), "never clear: never estimated"
    assert not StaticBackground.estimate(rgb, mask, clearance_px=0, min_frames=4).valid[4:12, 12:15].any()


def test_a_camera_that_moved_is_told_by_the_capture_not_pixel_by_pixel():
    """A moved camera still sees regions that look alike in every frame (a plain wall): judged pixel
    by pixel they would pass, and their median would be a wrong background for the rest."""
    rng = np.random.default_rng(1)
    V, H, W = 10, 24, 40
    rgb = rng.uniform(0, 1, (V, H, W, 3)).astype(np.float32)  # textured scene: changes as the camera moves
    rgb[:, :, :16] = 0.5 + rng.normal(0, 0.005, (V, H, 16, 3))  # the plain wall: the same in every frame
    mask = np.zeros((V, H, W), bool)
    mask[:, 10:14, 20:24] = True
    per_pixel = StaticBackground.estimate(rgb, mask, clearance_px=1)
    assert per_pixel.valid[:, :16].all() and 0.3 < per_pixel.agreement < 0.5
    whole = StaticBackground.estimate(rgb, mask, clearance_px=1, min_agreement=0.8)
    assert not whole.static and not whole.valid.any() and whole.agreement == per_pixel.agreement


@pytest.fixture(scope="module")
def blended_views(tmp_path_factory):
    """A tiny capture whose pixels average 3 x 3 rays: silhouette pixels mix sphere and background."""
    from gautoao_core.capture import read_capture
    from gautoao_core.reconstruct.data import load_views
    from gautoao_core.reconstruct.synthetic import write_synthetic_capture

    root = write_synthetic_capture(tmp_path_factory.mktemp("blend") / "capture", 10, 48, 36, supersample=3)
    cap = read_capture(root)
    return load_views(cap, list(range(len(cap))))


def test_one_pixel_of_clearance_keeps_the_edge_light_out_and_knows_more_of_the_scene(blended_views, splatter):
    """Silhouette pixels of the supersampled capture mix sphere and scene, so a frame in which a pixel
    touches the mask must not count towards its background; one pixel of clearance is enough, and
    every pixel more leaves more of the scene (the pixels edge pixels need) unknown."""
    v = blended_views
    truth = _synthetic_scene(v)
    est = {c: StaticBackground.estimate(v.rgb, v.mask, clearance_px=c) for c in (0, 1, 4)}
    err = {c: np.abs(b.rgb - truth).mean(-1)[b.valid].max() for c, b in est.items()}
    assert err[0] > 0.04, "touching frames mix the edge's light in"
    assert err[1] < 0.02 and err[4] < 0.02
    assert est[1].valid.sum() > 1.2 * est[4].valid.sum()
    # the fit estimates with the configured clearance
    cfg = ReconstructConfig(iterations=1, fit={"init_max_points": 300, "background": {"clearance_px": 1}})
    cloud = fused_cloud(v, max_points=cfg.fit.init_max_points)
    init = GaussianModel.from_cloud(cloud, cfg.fit.init_opacity, cfg.fit.sh_degree)
    fitter = Fitter(v, splatter, cfg, init, cloud.extent, seed=0)
    assert np.array_equal(fitter.background.valid, est[1].valid)


def _fit(views, splatter, background):
    train = views.subset([i for i in range(len(views)) if i % 5])
    test = views.subset([0, 5])
    cfg = ReconstructConfig(iterations=120, fit={"densify": {"refine_start_iter": 20, "refine_every": 20},
                                                 "init_max_points": 600, "background": {"mode": background}})
    cloud = fused_cloud(train, max_points=cfg.fit.init_max_points)
    init = GaussianModel.from_cloud(cloud, cfg.fit.init_opacity, cfg.fit.sh_degree)
    res = Fitter(train, splatter, cfg, init, cloud.extent, seed=0).run()
    return res, render(splatter, res.model, test.T_E_C, test.intrinsics.K, test.width, test.height), test


def _synthetic_scene(views):
    """The synthetic capture's scene behind the object (H, W, 3): a function of the ray direction
    (reconstruct/synthetic.py), so it is known exactly, as no estimate is."""
    K = views.intrinsics.K
    u = np.arange(views.width, dtype=np.float64)
    return np.broadcast_to(0.3 + 0.2 * np.sin(2.9 * ((u - K[0, 2]) / K[0, 0])[:, None] + np.array([0.0, 1.0, 2.0])),
                           (views.height, views.width, 3)).astype(np.float32)


def test_static_background_explains_mixed_edge_pixels_better_than_black(blended_views, splatter):
    res_black, out_black, test = _fit(blended_views, splatter, "black")
    res, out, _ = _fit(blended_views, splatter, "static")
    assert res_black.background is None and res.background is not None
    # Held-out pixels on either side of the silhouette mix sphere and scene, which only a model
    # fitted over the scene gets right. Both renders are composited over the true scene and scored
    # on the same pixels, so neither the estimate nor where it is known favours one of them.
    m = test.mask.astype(bool)
    edge = dilate_masks(m, 1) & dilate_masks(~m, 1)
    assert edge.sum() >= 20
    scene = _synthetic_scene(test)

    def psnr(o):
        return masked_psnr(o.colors.numpy() + (1 - o.alphas.numpy()) * scene, test.rgb, edge)

    assert psnr(out) > psnr(out_black) + 1.0, (psnr(out_black), psnr(out))
    # Far from the masks the model stays transparent (the alpha loss still holds outside the band).
    far = ~dilate_masks(m, 3)
    assert out.alphas.numpy()[..., 0][far].mean() < 0.05


def test_background_median_in_chunks_equals_one_pass(monkeypatch):
    import gautoao_core.reconstruct.background as background_module

    rng = np.random.default_rng(2)
    rgb = rng.uniform(0, 1, (9, 30, 40, 3)).astype(np.float32)
    rgb[:, :, :20] = 0.3 + rng.normal(0, 0.01, (9, 30, 20, 3))
    mask = np.zeros((9, 30, 40), bool)
    mask[::2, 5:10, 5:12] = True
    whole = StaticBackground.estimate(rgb, mask, clearance_px=1)
    monkeypatch.setattr(background_module, "PIXEL_CHUNK", 9 * 7)  # 7 pixels per chunk, boundaries inside rows
    chunked = StaticBackground.estimate(rgb, mask, clearance_px=1)
    assert whole.valid.any() and not whole.valid.all()
    assert np.array_equal(whole.valid, chunked.valid) and np.array_equal(whole.rgb, chunked.rgb)
    assert whole.agreement == chunked.agreement


@pytest.mark.parametrize("frames", [1, 2, 3, 8, 41])
def test_the_median_over_the_clear_frames_is_numpys_nanmedian(frames):
    import warnings

    from gautoao_core.reconstruct.background import nan_median_frames

    rng = np.random.default_rng(frames)
    vals = rng.uniform(0, 1, (frames, 200, 3)).astype(np.float32)
    present = rng.uniform(size=(frames, 200)) < 0.5
    present[rng.integers(0, frames, 200), np.arange(200)] = True  # every pixel is clear at least once
    vals[~present] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        expected = np.nanmedian(vals, axis=0)
    assert np.allclose(nan_median_frames(vals, present.sum(0)), expected, atol=1e-7)


def test_the_unseen_background_is_learned_from_the_edge_pixels_the_frames_share(blended_views, splatter):
    """Pixels clear in too few frames for a median get a colour of their own, fitted through the
    composited edge pixels; it moves from black towards the scene that is really there."""
    train = blended_views.subset([i for i in range(len(blended_views)) if i % 5])
    cfg = ReconstructConfig(iterations=150, fit={"densify": {"refine_start_iter": 20, "refine_every": 20},
                                                 "init_max_points": 600,
                                                 "background": {"min_frames": len(train) - 1, "learn_unseen": True,
                                                                "lr": 0.05}})
    cloud = fused_cloud(train, max_points=cfg.fit.init_max_points)
    init = GaussianModel.from_cloud(cloud, cfg.fit.init_opacity, cfg.fit.sh_degree)
    bg = Fitter(train, splatter, cfg, init, cloud.extent, seed=0).run().background
    assert bg.learned is not None and bg.valid.all()
    # reference: the median wherever a pixel is clear at all (the fit was denied these pixels' medians)
    ref = StaticBackground.estimate(train.rgb, train.mask, cfg.fit.background.clearance_px, min_frames=1)
    band = dilate_masks(train.mask, cfg.fit.background.band_px) & ~train.mask.astype(bool)
    # learned pixels that the band of some frame covers, with a reference colour
    taught = bg.learned & band.any(0) & ref.valid
    assert taught.sum() >= 20
    err = np.abs(bg.rgb[taught] - ref.rgb[taught]).mean()
    black = np.abs(ref.rgb[taught]).mean()
    assert err < 0.6 * black, (err, black)
    untouched = bg.learned & ~band.any(0) & ~dilate_masks(train.mask, 1).any(0)
    assert np.all(bg.rgb[untouched] == 0)  # no gradient ever reached them: they stay black
