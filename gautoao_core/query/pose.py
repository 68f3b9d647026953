"""The part frame O in the end-effector frame E: origin, principal axes, extents.

Given the Gaussians of the selected part (centres in E) and their relevancy:

* origin: the relevancy-weighted centroid ``c = sum w_i x_i / sum w_i``;
* axes: eigenvectors of the weighted covariance ``sum w_i (x_i - c)(x_i - c)^T / sum w_i``,
  x_O along the largest variance, y_O the second, z_O = x_O cross y_O (right-handed);
* extents: along each axis, the ``percentiles`` (default 2.5 and 97.5) of the unweighted
  projected coordinates of the part's points, which ignores a few stray Gaussians.

Sign convention (deterministic, documented so a consumer can rely on it): each of x_O and y_O
is made to point along the first reference direction it is not nearly perpendicular to
(``|axis . ref| >= sign_tol``), from the list

    1. c / |c|, away from the E origin (the TCP), e.g. from the gripper towards the part;
    2. +z_E (the tool axis);
    3. +x_E;
    4. +y_E.

An axis is always decided by one of the E axes at the latest, since a unit vector cannot be nearly
perpendicular to all three. z_O then follows from the right-hand rule.

Degenerate spreads, where two principal variances differ by less than ``gap_tol`` times the
largest, have no unique axes; there the frame is fixed by the same reference list:

* largest two equal (a disc): z_O is the well-defined smallest axis (sign by the rule), x_O the
  projection of the first reference onto the disc plane that is not too short, y_O = z_O x x_O;
* smallest two equal (a rod): x_O is the rod axis (sign by the rule), y_O the projection of the
  first usable reference onto the plane normal to the rod, z_O = x_O x y_O;
* all three equal (a ball, or a single repeated point): the axes of E.

Points are sorted before any sum, so the result is bit-identical for any order of the input.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import GautoaoError, ShapeError
from ..types import check_shape

#: Minimum number of part points (with positive weight) for a pose.
MIN_POINTS = 3


class PoseError(GautoaoError):
    """The part's points cannot give a pose (too few, not finite, bad weights)."""


@dataclass
class PartPose:
    """The part frame O.

    T_E_O: (4, 4) float64, maps O coordinates into E. T_W_O: (4, 4) in W for the given T_W_E, or
    None. bounds: (3, 2) lower/upper percentile of the part's coordinates along x_O, y_O, z_O
    (metres, in O, so relative to the centroid). extents: (3,) ``bounds[:, 1] - bounds[:, 0]``.
    variances: (3,) weighted variances along the axes (descending, m^2). n_points: points used
    (positive weight). degenerate: "" or "disc" / "rod" / "ball" (see the module docstring).
    """

    T_E_O: np.ndarray
    T_W_O: np.ndarray | None
    bounds: np.ndarray
    extents: np.ndarray
    variances: np.ndarray
    n_points: int
    total_weight: float
    degenerate: str = ""

    @property
    def center_E(self) -> np.ndarray:
        """(3,) centre of the percentile box in E (differs from the weighted centroid)."""
        mid = self.bounds.mean(axis=1)
        return self.T_E_O[:3, :3] @ mid + self.T_E_O[:3, 3]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: matrices as nested lists."""
        return {
            "T_E_O": self.T_E_O.tolist(),
            "T_W_O": None if self.T_W_O is None else self.T_W_O.tolist(),
            "extents_m": self.extents.tolist(),
            "bounds_m": self.bounds.tolist(),
            "variances_m2": self.variances.tolist(),
            "n_points": self.n_points,
            "total_weight": self.total_weight,
            "degenerate": self.degenerate,
        }


def part_pose(
    points_E: Any,
    weights: Any = None,
    T_W_E: Any = None,
    *,
    percentiles: tuple[float, float] = (2.5, 97.5),
    gap_tol: float = 0.01,
    sign_tol: float = 0.05,
) -> PartPose:
    """The part frame from its points.

    points_E: (N, 3) part Gaussian centres in E (metres). weights: (N,) non-negative relevancy
    (None = all 1); points of weight 0 are ignored. T_W_E: (4, 4) arm pose for T_W_O, or None.
    percentiles: (low, high) for the extents, 0 <= low < high <= 100.
    gap_tol: relative eigenvalue gap below which two axes count as equal (see module docstring).
    sign_tol: |axis . reference| needed for a reference to decide an axis sign.

    Raises ShapeError on wrong shapes and PoseError when fewer than 3 points have positive weight
    or any value is not finite.
    """
    pts = np.asarray(points_E, dtype=np.float64)
    check_shape("part_pose points_E", pts, (None, 3))
    n = pts.shape[0]
    w = np.ones(n) if weights is None else np.asarray(weights, dtype=np.float64).reshape(-1)
    if w.shape != (n,):
        raise ShapeError(f"part_pose weights: expected shape ({n},) to match points_E, got {w.shape}")
    if not (np.isfinite(pts).all() and np.isfinite(w).all()):
        raise PoseError("part_pose: points or weights contain NaN or inf; drop those Gaussians first")
    if (w < 0).any():
        raise PoseError("part_pose: weights must be >= 0 (use the relevancy, not a log score)")
    lo_p, hi_p = percentiles
    if not 0 <= lo_p < hi_p <= 100:
        raise PoseError(f"part_pose: percentiles must satisfy 0 <= low < high <= 100, got {percentiles}")
    keep = w > 0
    if int(keep.sum()) < MIN_POINTS:
        raise PoseError(
            f"part_pose: the part has {int(keep.sum())} point(s) with positive weight (of {n}); at least "
            f"{MIN_POINTS} are needed for a frame. The part query selected (almost) nothing: check the "
            "part phrase, or lower the part threshold")
    if not keep.all():  # usually every weight is positive: no copy then
        pts, w = pts[keep], w[keep]
    # Canonical order: sums become independent of the input order, to the last bit.
    order = _canonical_order(pts, w)
    pts, w = pts[order], w[order]

    total = float(w.sum())
    c = (w[:, None] * pts).sum(0) / total
    d = pts - c
    cov = (d * w[:, None]).T @ d / total
    cov = 0.5 * (cov + cov.T)
    evals, evecs = np.linalg.eigh(cov)  # ascending
    evals, evecs = evals[::-1].clip(min=0.0), evecs[:, ::-1]
    R, degenerate = _axes(evals, evecs, c, gap_tol, sign_tol)

    T_E_O = np.eye(4)
    T_E_O[:3, :3] = R
    T_E_O[:3, 3] = c
    # (3, 2); one partition of each contiguous axis row for both percentiles (not three strided columns)
    bounds = np.percentile(np.ascontiguousarray((d @ R).T), [lo_p, hi_p], axis=1, overwrite_input=True).T.copy()
    T_W_O = None
    if T_W_E is not None:
        T = np.asarray(T_W_E, dtype=np.float64)
        check_shape("part_pose T_W_E", T, (4, 4))
        if not np.isfinite(T).all():
            raise PoseError("part_pose: T_W_E contains NaN or inf")
        T_W_O = T @ T_E_O
    variances = np.array([R[:, i] @ cov @ R[:, i] for i in range(3)])
    return PartPose(T_E_O=T_E_O, T_W_O=T_W_O, bounds=bounds, extents=bounds[:, 1] - bounds[:, 0],
                    variances=variances, n_points=int(len(pts)), total_weight=total, degenerate=degenerate)


#: More tied x values than this and the full lexsort is quicker than ordering each run.
_MAX_TIES = 256


def _canonical_order(pts: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The lexicographic order of the rows (x, y, z, weight), as ``np.lexsort`` gives it.

    A sort on x alone gives that permutation except inside runs of equal x (float32 centres share
    an x a few times in 30k); each run is then put back in input order and ordered by (y, z,
    weight) with a stable sort, as lexsort leaves full ties. numpy's default (vectorised, unstable)
    sort is four times faster than its stable one here, and the whole is a seventh of the full lexsort;
    many runs fall back to it."""
    order = np.argsort(pts[:, 0])
    x = pts[order, 0]
    tied = np.flatnonzero(x[1:] == x[:-1])  # x[i] == x[i + 1]
    if len(tied) > _MAX_TIES:
        return np.lexsort((w, pts[:, 2], pts[:, 1], pts[:, 0]))
    starts = tied[np.r_[True, tied[1:] != tied[:-1] + 1]] if len(tied) else tied
    for a in starts:
        b = a + 1
        while b < len(x) and x[b] == x[a]:
            b += 1
        run = np.sort(order[a:b])  # input order, which lexsort keeps among full ties
        order[a:b] = run[np.lexsort((w[run], pts[run, 2], pts[run, 1]))]
    return order


def _references(c: np.ndarray) -> list[np.ndarray]:
    refs = []
    nc = float(np.linalg.norm(c))
    if nc > 1e-9:
        refs.append(c / nc)
    refs += [np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])]
    return refs


def _orient(axis: np.ndarray, refs: list[np.ndarray], tol: float) -> np.ndarray:
    for r in refs:
        dot = float(axis @ r)
        if abs(dot) >= tol:
            return axis if dot > 0 else -axis
    return axis  # unreachable for a unit axis and tol <= 1/sqrt(3)


def _in_plane(normal: np.ndarray, refs: list[np.ndarray], tol: float) -> np.ndarray:
    """Unit projection onto the plane normal to ``normal`` of the first reference that survives."""
    for r in refs:
        p = r - (r @ normal) * normal
        norm = float(np.linalg.norm(p))
        if norm >= max(tol, 1e-6):
            return p / norm
    raise AssertionError("no reference projects onto the plane")  # impossible: E axes span R^3


def _axes(evals: np.ndarray, evecs: np.ndarray, c: np.ndarray, gap_tol: float, sign_tol: float) -> tuple[np.ndarray, str]:
    refs = _references(c)
    l1, l2, l3 = (float(v) for v in evals)
    scale = max(l1, 1e-300)
    eq12 = (l1 - l2) <= gap_tol * scale
    eq23 = (l2 - l3) <= gap_tol * scale
    if l1 <= 1e-24 or (eq12 and eq23):
        return np.eye(3), "ball"
    if eq12:
        z = _orient(evecs[:, 2], refs, sign_tol)
        x = _in_plane(z, refs, sign_tol)
        y = np.cross(z, x)
        return np.stack([x, y, z], axis=1), "disc"
    x = _orient(evecs[:, 0], refs, sign_tol)
    if eq23:
        y = _in_plane(x, refs, sign_tol)
        degenerate = "rod"
    else:
        y = _orient(evecs[:, 1], refs, sign_tol)
        # Re-orthogonalise against rounding so R is a rotation to machine precision.
        y = y - (y @ x) * x
        y /= np.linalg.norm(y)
        degenerate = ""
    z = np.cross(x, y)
    return np.stack([x, y, z], axis=1), degenerate
