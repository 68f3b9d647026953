"""``query.eval_sampling``: the evaluation's maps rasterised as fitted (area) or point-sampled, where a
Gaussian thinner than a pixel keeps its opacity on the pixel it crosses (query/evaluate.py map_splatter)."""

import numpy as np
import pytest

from gautoao_core.components import SplatterRef
from gautoao_core.query.answer import SceneContext
from gautoao_core.query.engine import QueryScene
from gautoao_core.query.evaluate import map_splatter, render_in_box
from gautoao_core.registry import load_registry

W, H, F, Z = 64, 48, 100.0, 0.5
PX = Z / F  # one pixel at the scene's depth (m)


def _scene() -> QueryScene:
    """A needle (0.05 px across, 20 px long, through the centres of column W / 2, which a point-sampled label
    would give it) and a ball 8 px across (15 px to its right)."""
    ys = np.linspace(-10 * PX, 10 * PX, 21)
    needle = np.stack([np.full_like(ys, 0.5 * PX), ys, np.full_like(ys, Z)], 1)
    n_scale = np.tile([0.05 * PX, 0.6 * PX, 0.05 * PX], (len(ys), 1))
    ball = np.array([[15 * PX, 0.0, Z]])
    means = np.concatenate([needle, ball]).astype(np.float32)
    scales = np.concatenate([n_scale, [[4 * PX] * 3]]).astype(np.float32)
    n = len(means)
    quats = np.tile(np.array([1.0, 0, 0, 0], np.float32), (n, 1))
    return QueryScene(means, quats, scales, np.full(n, 0.95, np.float32), np.full((n, 3), 0.5, np.float32),
                      {"subpart": np.ones((n, 4), np.float32)}, np.ones((n, 4), np.float32))


@pytest.fixture(scope="module")
def ctx() -> SceneContext:
    K = np.array([[F, 0, W / 2 - 0.5], [0, F, H / 2 - 0.5], [0, 0, 1]])
    splatter = load_registry().create("splatter", "cpu", {"rasterize_mode": "antialiased", "eps2d": 0.1})
    return SceneContext(scene=_scene(), splatter=splatter, clip=None, T_E_C=np.eye(4)[None], K=K, width=W,
                        height=H, T_W_E=None)


def _alpha(sc: SceneContext) -> np.ndarray:
    Kr = sc.K + np.array([[0, 0, 0.5], [0, 0, 0.5], [0, 0, 0]])
    _, alpha = render_in_box(sc, np.ones((len(sc.scene), 1), np.float32), np.eye(4), Kr)
    return alpha


def test_point_sampling_keeps_a_sub_pixel_part_on_its_pixels(ctx):
    import dataclasses

    reg, ref = load_registry(), SplatterRef(plugin="cpu")
    assert map_splatter(ctx, reg, ref, "area") is ctx.splatter
    point = map_splatter(ctx, reg, ref, "point")
    assert (point.options.rasterize_mode, point.options.eps2d) == ("classic", ctx.splatter.options.eps2d)
    area, pt = _alpha(ctx), _alpha(dataclasses.replace(ctx, splatter=point))
    col = W // 2  # the needle's column
    rows = slice(H // 2 - 6, H // 2 + 7)
    assert area[rows, col].max() < 0.5  # antialiased: its mass spread over the pixel
    assert pt[rows, col].min() > 0.8  # point-sampled: the needle owns its pixels
    assert pt[rows, col + 2].max() < 0.05  # and no more than them
    # a Gaussian many pixels across renders the same either way
    ball = (slice(H // 2 - 2, H // 2 + 3), slice(col + 13, col + 18))
    np.testing.assert_allclose(pt[ball], area[ball], atol=0.03)


def test_a_scene_fitted_classic_is_rendered_as_it_is(ctx):
    import dataclasses

    reg = load_registry()
    classic = reg.create("splatter", "cpu", {"rasterize_mode": "classic", "eps2d": 0.3})
    sc = dataclasses.replace(ctx, splatter=classic)
    assert map_splatter(sc, reg, SplatterRef(plugin="cpu"), "point") is classic
