"""Initial points on structures under 3 px wide (reconstruct/thin.py): a rod thinner than a pixel,
standing on a ball, seen by cameras around it, must start with Gaussians along it."""

from __future__ import annotations

import numpy as np
import pytest

from gautoao_core.reconstruct.data import Views
from gautoao_core.reconstruct.gaussians import GaussianModel
from gautoao_core.reconstruct.init import fused_cloud
from gautoao_core.reconstruct.thin import hull_share, thin_pixels
from gautoao_core.types import Intrinsics

W, H, F, DIST = 80, 96, 200.0, 0.5
#: the rod: x = z = 0, y in [-0.06, 0.06] (0.3 mm thick: 0.12 px at 0.5 m); the ball below its end
ROD = (-0.06, 0.06)
BALL_C, BALL_R = np.array([0.0, 0.08, 0.0]), 0.02


def _pose(a: float) -> np.ndarray:
    """T_E_C of a camera at DIST on the x-z circle, looking at the origin, image y along E's y."""
    s, c = np.sin(a), np.cos(a)
    T = np.eye(4)
    T[:3, :3] = np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]])  # columns: x_c, y_c, z_c in E
    T[:3, 3] = DIST * np.array([s, 0, -c])
    return T


def _render(T_E_C: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(depth, mask) of the ball (ray-cast per pixel) and the rod (the pixels its axis crosses)."""
    v, u = np.mgrid[0:H, 0:W]
    d_c = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u, float)], -1)
    d = d_c @ T_E_C[:3, :3].T  # un-normalised: t is the camera z-depth
    o = T_E_C[:3, 3] - BALL_C
    a, b, c = (d * d).sum(-1), 2 * (d @ o), o @ o - BALL_R ** 2
    disc = b * b - 4 * a * c
    depth = np.where(disc > 0, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), 0.0)
    T_C_E = np.linalg.inv(T_E_C)
    ys = np.linspace(*ROD, 2000)
    pc = np.stack([np.zeros_like(ys), ys, np.zeros_like(ys)], 1) @ T_C_E[:3, :3].T + T_C_E[:3, 3]
    uu = np.round(pc[:, 0] / pc[:, 2] * K[0, 0] + K[0, 2]).astype(int)
    vv = np.round(pc[:, 1] / pc[:, 2] * K[1, 1] + K[1, 2]).astype(int)
    ok = (uu >= 0) & (uu < W) & (vv >= 0) & (vv < H) & ((depth[vv.clip(0, H - 1), uu.clip(0, W - 1)] == 0)
                                                       | (pc[:, 2] < depth[vv.clip(0, H - 1), uu.clip(0, W - 1)]))
    depth[vv[ok], uu[ok]] = pc[ok, 2]
    return depth.astype(np.float32), depth > 0


@pytest.fixture(scope="module")
def rod_views() -> Views:
    intr = Intrinsics(W, H, F, F, (W - 1) / 2, (H - 1) / 2)
    poses = np.stack([_pose(a) for a in np.linspace(-0.6, 0.6, 8)])
    depth, mask = zip(*(_render(T, intr.K) for T in poses), strict=True)
    rgb = np.full((len(poses), H, W, 3), 0.5, np.float32)
    return Views(rgb, np.stack(depth), np.stack(mask), poses, intr, list(range(len(poses))),
                 [f"f{i}" for i in range(len(poses))])


def _near_rod(points: np.ndarray, tol: float) -> np.ndarray:
    """bool: points within ``tol`` of the rod's axis, off the ball."""
    off_axis = np.linalg.norm(points[:, [0, 2]], axis=1)
    return (off_axis < tol) & (points[:, 1] > ROD[0] - tol) & (points[:, 1] < ROD[1] - BALL_R / 2)


def test_thin_pixels_are_the_structures_an_erosion_deletes():
    m = np.zeros((40, 40), bool)
    m[5:30, 5] = True        # 1 px wide
    m[5:30, 10:12] = True    # 2 px wide
    m[20:35, 20:35] = True   # a square
    m[10:20, 27] = True      # a 1 px spike on the square
    thin = thin_pixels(m)
    assert thin[5:30, 5].all() and thin[5:30, 10:12].all() and thin[10:20, 27].all()
    assert not thin[20:35, 20:35].any()  # the square keeps its own pixels, edges included


def test_the_fused_init_misses_the_rod_and_the_thin_init_follows_it(rod_views):
    footprint = DIST / F
    plain = fused_cloud(rod_views, max_points=4000)
    assert plain.n_thin == 0 and plain.max_scale is None
    assert _near_rod(plain.points, footprint).sum() == 0  # the erosion deleted it in every view
    cloud = fused_cloud(rod_views, max_points=4000, thin=True)
    assert cloud.n_thin > 0
    on_rod = _near_rod(cloud.points, footprint)
    assert on_rod[-cloud.n_thin:].mean() > 0.9 and on_rod[:-cloud.n_thin].sum() == 0
    ys = np.sort(cloud.points[on_rod, 1])
    assert ys[0] < ROD[0] + 0.005 and ys[-1] > ROD[1] - BALL_R and np.diff(ys).max() < 4 * footprint
    # the fused points are those of the plain init; the rod's Gaussians start at most a pixel across
    np.testing.assert_array_equal(cloud.points[:-cloud.n_thin], plain.points)
    scales = np.exp(GaussianModel.from_cloud(cloud).log_scales[:, 0])
    assert np.all(scales[-cloud.n_thin:] <= 0.5 * footprint * (1 + 1e-5))
    assert np.isinf(cloud.max_scale[:-cloud.n_thin]).all()


def test_a_thin_pixel_whose_depth_is_the_background_is_left_out(rod_views):
    """The masks of the other views reject a point that a wrong depth put behind the object."""
    bad = Views(rod_views.rgb, rod_views.depth.copy(), rod_views.mask, rod_views.T_E_C, rod_views.intrinsics,
                rod_views.indices, rod_views.names)
    thin = thin_pixels(bad.mask[0])
    bad.depth[0][thin] += 0.3  # view 0 sees the rod's pixels at the wall behind it
    cloud = fused_cloud(bad, max_points=4000, thin=True)
    far = np.linalg.norm(cloud.points[-cloud.n_thin:], axis=1) > 0.15
    assert not far.any()
    pts = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.3], [0.03, 0.0, 0.0], [0.3, 0.3, 0.0]])
    share = hull_share(pts, rod_views, rod_views.T_E_C, tol_px=1)
    assert share[0] == 1.0 and share[1] < 0.5 and share[2] == 0.0
    assert np.isnan(share[3])  # outside every image: no view has a say
