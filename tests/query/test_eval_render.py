"""The evaluation's renders at the capture's own resolution, inside the Gaussians' footprint: the same
pixels as a render of the whole image, and nothing outside the footprint."""

import numpy as np
import pytest

from gautoao_core.query.answer import SceneContext
from gautoao_core.query.engine import QueryScene
from gautoao_core.query.evaluate import footprint_box, render_in_box
from gautoao_core.query.virtual_view import render_channels
from gautoao_core.registry import load_registry

W, H = 160, 120


@pytest.fixture(scope="module")
def ctx():
    rng = np.random.default_rng(0)
    n = 300
    # a small cloud 0.4 m in front of the camera, off the image centre: it covers a corner of the view
    means = (np.array([0.03, -0.02, 0.4]) + rng.normal(0, 0.01, (n, 3))).astype(np.float32)
    quats = np.tile(np.array([1.0, 0, 0, 0], np.float32), (n, 1))
    scales = rng.uniform(0.001, 0.003, (n, 3)).astype(np.float32)
    scene = QueryScene(means, quats, scales, np.full(n, 0.8, np.float32), np.full((n, 3), 0.5, np.float32),
                       {"subpart": rng.normal(size=(n, 8)).astype(np.float32)}, rng.normal(size=(n, 4)).astype(np.float32))
    K = np.array([[150.0, 0, W / 2 - 0.5], [0, 150.0, H / 2 - 0.5], [0, 0, 1]])
    return SceneContext(scene=scene, splatter=load_registry().create("splatter", "cpu"), clip=None,
                        T_E_C=np.eye(4)[None], K=K, width=W, height=H, T_W_E=None)


def test_the_render_in_the_footprint_equals_the_whole_image(ctx):
    Kr = ctx.K + np.array([[0, 0, 0.5], [0, 0, 0.5], [0, 0, 0]])
    view = np.eye(4)
    chans = np.concatenate([ctx.scene.clip["subpart"], np.ones((len(ctx.scene), 1), np.float32)], 1)
    full, _, full_alpha = render_channels(ctx.splatter, ctx.scene, chans, view, Kr, W, H)
    x0, y0, x1, y1 = footprint_box(ctx.scene, view, Kr, W, H)
    assert 0 < (x1 - x0) * (y1 - y0) < W * H / 3  # a crop, not the image
    img, alpha = render_in_box(ctx, chans, view, Kr)
    assert full_alpha.max() > 0.5
    np.testing.assert_allclose(img, full, atol=1e-5)
    np.testing.assert_allclose(alpha, full_alpha, atol=1e-5)
    # a subset's footprint: its own channels are all inside it
    keep = np.flatnonzero(ctx.scene.means[:, 0] > 0.03)
    only = np.zeros_like(chans)
    only[keep] = chans[keep]
    sub_full, _, _ = render_channels(ctx.splatter, ctx.scene, only, view, Kr, W, H)
    sub, _ = render_in_box(ctx, only, view, Kr, keep=keep)
    np.testing.assert_allclose(sub, sub_full, atol=1e-5)


def test_nothing_in_front_of_the_camera_renders_nothing(ctx):
    behind = np.diag([1.0, 1.0, -1.0, 1.0])  # the camera turned away: every centre at z < 0
    behind[0, 0] = -1.0  # a proper rotation (180 degrees about y)
    assert footprint_box(ctx.scene, behind, ctx.K, W, H) == (0, 0, 0, 0)
    img, alpha = render_in_box(ctx, np.ones((len(ctx.scene), 2), np.float32), behind, ctx.K)
    assert img.shape == (H, W, 2) and not img.any() and not alpha.any()
