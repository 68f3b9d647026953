"""The minimum-support rule in pixels: a part's pieces are judged by what the capture views see of them."""

import numpy as np
import pytest

from gautoao_core.errors import ShapeError
from gautoao_core.query.engine import QueryScene, TwoStageOptions, part_pieces
from gautoao_core.query.graph import knn_graph, largest_component
from gautoao_core.query.support import SupportViews, piece_pixels, support_views, supported, supported_part
from gautoao_core.registry import load_registry

F, W, H = 300.0, 160, 120
K = np.array([[F, 0, W / 2], [0, F, H / 2], [0, 0, 1.0]])


@pytest.fixture(scope="module")
def splatter():
    return load_registry().create("splatter", "cpu")


def _look_at(eye):
    """T_E_C of an OpenCV camera at ``eye`` looking at the origin, z up in the image's -y."""
    z = -np.asarray(eye, float) / np.linalg.norm(eye)
    x = np.cross(z, [0, 0, 1.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, np.cross(z, x), z], 1)
    T[:3, 3] = eye
    return T


def _ring(n=6, r=0.4):
    return np.stack([_look_at([r * np.cos(a), r * np.sin(a), 0.05]) for a in np.linspace(0, 2 * np.pi, n, endpoint=False)])


def _scene(extra=None):
    """A blob (300 Gaussians), a needle 3 cm long and about a pixel wide (30), a speck (2), 5 cm apart."""
    rng = np.random.default_rng(0)
    blob = rng.uniform(-0.006, 0.006, (300, 3)) + [0.0, 0.0, -0.05]
    needle = np.stack([np.zeros(30), np.zeros(30), np.linspace(0.0, 0.03, 30)], 1) + [0.0, 0.0, 0.0]
    speck = np.array([[0.0, 0.0, 0.08], [0.0, 0.0, 0.0805]])
    parts = [blob, needle, speck] + ([extra] if extra is not None else [])
    scales = [np.full((300, 3), 0.002), np.full((30, 3), 0.0009), np.full((2, 3), 0.0002)]
    if extra is not None:
        scales.append(np.full((len(extra), 3), 0.004))
    means = np.concatenate(parts).astype(np.float32)
    n = len(means)
    scene = QueryScene(means, np.tile(np.float32([1, 0, 0, 0]), (n, 1)), np.concatenate(scales).astype(np.float32),
                       np.full(n, 0.99, np.float32), np.full((n, 3), 0.5, np.float32), {}, np.zeros((n, 2), np.float32))
    return scene, np.repeat(np.arange(len(parts)), [len(p) for p in parts])


def test_supported_counts_views_that_reach_the_pixels():
    px = np.array([[10, 10, 10, 0], [4, 4, 3, 4], [3, 3, 3, 3], [50, 0, 0, 0]])
    assert supported(px, 4, 3).tolist() == [True, True, False, False]
    assert supported(px, 3, 4).tolist() == [False, True, True, False]
    assert supported(px[:, :2], 4, 3).tolist() == [True, True, False, False]  # fewer views than asked: all of them
    assert supported(np.zeros((0, 3), int), 4, 3).tolist() == []


def test_the_views_keep_a_needle_and_drop_a_speck(splatter):
    scene, piece = _scene()
    graph = knn_graph(scene.means, 8, 0.004)
    cand = np.arange(len(scene))
    views = support_views(_ring(), None, K, W, H, 12)
    part, info = supported_part(cand, graph, splatter, scene, cand, views, 4, 3)
    kept = np.unique(piece[part]).tolist()
    assert kept == [0, 1] and info["kept"] == 2 and info["pieces"] == 3
    assert np.unique(piece[largest_component(cand, graph, 0.2)]).tolist() == [0]  # 30 < 0.2 x 300 Gaussians
    # the engine's rule: the pieces the fraction rule keeps, then those the views support when they are known
    loose = TwoStageOptions(part_min_piece=0.005)  # every piece passes the fraction (2 >= 0.005 x 300)
    by_both, both_info = part_pieces(cand, graph, splatter, scene, cand, loose, views)
    by_frac, frac_info = part_pieces(cand, graph, splatter, scene, cand, loose, None)
    assert np.array_equal(by_both, part) and both_info["rule"] == "fraction and pixels"
    assert np.unique(piece[by_frac]).tolist() == [0, 1, 2] and frac_info["rule"] == "fraction"
    off, _ = part_pieces(cand, graph, splatter, scene, cand, loose.model_copy(update={"part_support_px": 0}), views)
    assert np.array_equal(off, by_frac)
    strict, _ = part_pieces(cand, graph, splatter, scene, cand, TwoStageOptions(), views)  # the default 0.2
    assert np.unique(piece[strict]).tolist() == [0]


def test_what_lies_in_front_hides_a_piece(splatter):
    """A wall of opaque Gaussians between the one camera and the needle: the view sees none of it."""
    eye = np.array([0.4, 0.0, 0.015])
    yy, zz = np.meshgrid(np.linspace(-0.02, 0.02, 15), np.linspace(-0.01, 0.045, 20))
    wall = np.stack([np.full(yy.size, 0.2), yy.ravel(), zz.ravel()], 1)
    scene, piece = _scene(extra=wall)
    labels = np.where(piece == 1, 0, -1)
    views = SupportViews(np.linalg.inv(_look_at(eye))[None], K, W, H)
    alone = np.flatnonzero(piece != 3)
    assert piece_pixels(splatter, scene, labels, 1, alone, views)[0, 0] >= 10
    assert piece_pixels(splatter, scene, labels, 1, np.arange(len(scene)), views)[0, 0] == 0


def test_support_views_spread_and_shapes():
    T = _ring(10)
    v = support_views(T, [0, 2, 3, 5, 6, 8, 9], K, W, H, 3)
    assert len(v.view_mats) == 3 and np.allclose(v.view_mats[0], np.linalg.inv(T[0]))
    assert np.allclose(v.view_mats[-1], np.linalg.inv(T[9]))
    with pytest.raises(ShapeError):
        SupportViews(np.eye(4), K, W, H)
    with pytest.raises(ShapeError, match="positive"):
        SupportViews(np.eye(4)[None], K, 0, H)
