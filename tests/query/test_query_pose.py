"""The part frame: centroid, principal axes with the documented sign rule, extents, T_W_O."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gautoao_core.errors import ShapeError
from gautoao_core.query.pose import PoseError, part_pose

E_AXES = [np.array([0.0, 0, 1]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0])]


def expected_sign_ref(axis, centroid, tol=0.05):
    """The documented rule, written out independently: first reference with |axis.ref| >= tol."""
    refs = ([centroid / np.linalg.norm(centroid)] if np.linalg.norm(centroid) > 1e-9 else []) + E_AXES
    return next(r for r in refs if abs(axis @ r) >= tol)


def cloud(rotation, centre, half_sizes, n=4000, seed=0):
    rng = np.random.default_rng(seed)
    local = rng.uniform(-1, 1, size=(n, 3)) * np.asarray(half_sizes)
    return centre + local @ rotation.T


@pytest.mark.parametrize("seed", range(6))
def test_recovers_a_known_rotation_up_to_the_documented_sign(seed):
    R0 = Rotation.random(random_state=seed).as_matrix()
    centre = np.array([0.02, -0.01, 0.12])
    pts = cloud(R0, centre, (0.08, 0.03, 0.01), seed=seed)
    pose = part_pose(pts)
    R = pose.T_E_O[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    for i in range(3):
        assert abs(R[:, i] @ R0[:, i]) > 0.995  # same axis, largest variance first
    for i in range(2):  # x_O and y_O follow the sign rule; z_O = x_O x y_O
        assert R[:, i] @ expected_sign_ref(R[:, i], pose.T_E_O[:3, 3]) > 0
    np.testing.assert_allclose(R[:, 2], np.cross(R[:, 0], R[:, 1]), atol=1e-12)
    np.testing.assert_allclose(pose.T_E_O[:3, 3], pts.mean(0), atol=1e-12)
    assert pose.degenerate == ""


def test_first_axis_points_away_from_the_end_effector():
    # A rod along E-x hanging at x > 0: the first axis must point to +x (away from the TCP) ...
    R0 = np.eye(3)
    pose = part_pose(cloud(R0, [0.2, 0.0, 0.0], (0.05, 0.01, 0.004)))
    assert pose.T_E_O[:3, 0] @ [1, 0, 0] > 0.99
    # ... and to -x when the same rod hangs on the other side.
    pose = part_pose(cloud(R0, [-0.2, 0.0, 0.0], (0.05, 0.01, 0.004)))
    assert pose.T_E_O[:3, 0] @ [-1, 0, 0] > 0.99


def test_ambiguous_centroid_falls_back_to_e_z():
    # Centred on the E origin: the centroid gives no direction, +z_E decides.
    Rz = Rotation.from_euler("x", 30, degrees=True).as_matrix()
    pts = cloud(Rz, [0, 0, 0], (0.01, 0.06, 0.002), seed=3)
    pts -= pts.mean(0)
    pose = part_pose(pts)
    x = pose.T_E_O[:3, 0]
    assert abs(x @ Rz[:, 1]) > 0.99 and x[2] > 0


def test_weighted_centroid_and_covariance():
    rng = np.random.default_rng(7)
    pts = rng.normal(size=(500, 3)) * [0.05, 0.02, 0.01] + [0, 0, 0.1]
    w = rng.random(500)
    pose = part_pose(pts, w)
    c = (w[:, None] * pts).sum(0) / w.sum()
    np.testing.assert_allclose(pose.T_E_O[:3, 3], c, atol=1e-12)
    cov = ((pts - c) * w[:, None]).T @ (pts - c) / w.sum()
    R = pose.T_E_O[:3, :3]
    np.testing.assert_allclose(R.T @ cov @ R, np.diag(pose.variances), atol=1e-12)
    assert pose.variances[0] >= pose.variances[1] >= pose.variances[2]
    # Zero-weight points are ignored entirely (outliers far away change nothing).
    far = np.vstack([pts, [[5.0, 5.0, 5.0]] * 10])
    again = part_pose(far, np.concatenate([w, np.zeros(10)]))
    np.testing.assert_allclose(again.T_E_O, pose.T_E_O, atol=1e-12)
    assert again.n_points == 500


def test_deterministic_under_permutation():
    R0 = Rotation.random(random_state=11).as_matrix()
    pts = cloud(R0, [0.0, 0.03, 0.15], (0.07, 0.02, 0.01), n=3001, seed=11)
    w = np.random.default_rng(1).random(len(pts))
    ref = part_pose(pts, w)
    for seed in range(3):
        perm = np.random.default_rng(seed).permutation(len(pts))
        other = part_pose(pts[perm], w[perm])
        assert np.array_equal(other.T_E_O, ref.T_E_O)
        assert np.array_equal(other.bounds, ref.bounds)


def test_extents_are_inner_percentiles():
    pts = cloud(np.eye(3), [0, 0, 0.1], (0.10, 0.03, 0.01), n=20000, seed=5)
    pose = part_pose(pts)
    # Uniform on [-a, a]: the 2.5..97.5 % range is 0.95 * 2a.
    np.testing.assert_allclose(pose.extents, 0.95 * 2 * np.array([0.10, 0.03, 0.01]), rtol=0.03)
    full = part_pose(pts, percentiles=(0, 100))
    # Full range on the estimated (very slightly tilted) axes: the true size, a hair more.
    np.testing.assert_allclose(full.extents, 2 * np.array([0.10, 0.03, 0.01]), rtol=0.03)
    coords = (pts - full.T_E_O[:3, 3]) @ full.T_E_O[:3, :3]
    np.testing.assert_allclose(full.bounds, np.stack([coords.min(0), coords.max(0)], 1), atol=1e-12)
    np.testing.assert_allclose(pose.center_E, [0, 0, 0.1], atol=2e-3)


def test_world_pose():
    pts = cloud(np.eye(3), [0, 0, 0.1], (0.05, 0.02, 0.01))
    T_W_E = np.eye(4)
    T_W_E[:3, :3] = Rotation.from_euler("zyx", [30, -20, 10], degrees=True).as_matrix()
    T_W_E[:3, 3] = [0.4, -0.1, 0.3]
    pose = part_pose(pts, T_W_E=T_W_E)
    np.testing.assert_allclose(pose.T_W_O, T_W_E @ pose.T_E_O, atol=1e-15)
    assert part_pose(pts).T_W_O is None
    d = pose.to_dict()
    assert np.array(d["T_E_O"]).shape == (4, 4) and d["n_points"] == len(pts)


def test_degenerate_shapes_follow_the_documented_rule():
    t = np.linspace(-1, 1, 41)[:, None]
    u = np.array([1.0, 2.0, 2.0]) / 3
    rod = part_pose(t * 0.1 * u + [0, 0, 0.2])
    assert rod.degenerate == "rod"
    x, y = rod.T_E_O[:3, 0], rod.T_E_O[:3, 1]
    assert abs(x @ u) == pytest.approx(1.0) and x @ [0, 0, 1] > 0  # centroid is on +z_E
    # y_O: the centroid direction (+z_E) projected onto the plane normal to the rod.
    want = np.array([0, 0, 1.0]) - (u[2]) * u
    np.testing.assert_allclose(y, want / np.linalg.norm(want), atol=1e-9)
    ang = np.linspace(0, 2 * np.pi, 72, endpoint=False)
    disc_pts = np.stack([0.05 * np.cos(ang), 0.05 * np.sin(ang), np.full_like(ang, 0.1)], 1)
    disc = part_pose(disc_pts)
    assert disc.degenerate == "disc"
    np.testing.assert_allclose(disc.T_E_O[:3, 2], [0, 0, 1], atol=1e-9)  # normal along +z_E
    ball = part_pose(np.array([[0.0, 0.0, 0.1]] * 4))
    assert ball.degenerate == "ball"
    np.testing.assert_allclose(ball.T_E_O[:3, :3], np.eye(3))
    for p in (rod, disc, ball):
        R = p.T_E_O[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)


def test_errors():
    with pytest.raises(PoseError, match="at least 3"):
        part_pose(np.zeros((2, 3)))
    with pytest.raises(PoseError, match="1 point"):
        part_pose(np.random.default_rng(0).random((10, 3)), np.r_[1.0, np.zeros(9)])
    with pytest.raises(PoseError, match="NaN"):
        part_pose(np.array([[0, 0, 0], [1, 0, 0], [0, np.nan, 0]]))
    with pytest.raises(PoseError, match=">= 0"):
        part_pose(np.eye(3), [1, -1, 1])
    with pytest.raises(ShapeError, match="points_E"):
        part_pose(np.zeros((5, 2)))
    with pytest.raises(ShapeError, match="weights"):
        part_pose(np.zeros((5, 3)), np.ones(4))
    with pytest.raises(ShapeError, match="T_W_E"):
        part_pose(np.eye(3), T_W_E=np.eye(3))
