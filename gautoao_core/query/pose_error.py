"""Part pose error: a returned part frame ``T_E_O`` against the part's true points.

* centroid error: ``|t_pred - c_true|`` in millimetres, ``t_pred`` the frame's origin (the
  relevancy-weighted centroid of the part set, :mod:`.pose`) and ``c_true`` the mean of the true
  points;
* axis error: principal axes have no sign, and two axes of nearly equal spread have no order, so
  the angle compares one axis only, the truth's *most distinct* one: the principal axis whose
  variance lies farthest (relative to the largest variance) from the other two. That is the long
  axis of a rod, the normal of a disc, and of a box with three distinct extents whichever is most
  isolated. The angle is ``acos(|a_pred . a_true|)`` in degrees (0..90, sign-free), with
  ``a_pred`` the column of ``T_E_O`` of the same rank (x_O largest variance, y_O, z_O smallest).
  Where even the most distinct axis is within ``gap_tol`` of another (a ball), no axis is defined
  and the angle is NaN.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ShapeError
from ..types import check_shape


@dataclass(frozen=True)
class PoseErrorResult:
    """centroid_mm: centroid distance (mm); axis_deg: angle of the most distinct axis (deg, NaN if
    undefined); axis_rank: which axis was compared (0 = largest variance, 2 = smallest, -1 = none)."""

    centroid_mm: float
    axis_deg: float
    axis_rank: int


def principal_axes(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centroid (3,), variances (3,) descending, axes (3, 3) as columns in the same order)."""
    c = points.mean(0)
    d = points - c
    evals, evecs = np.linalg.eigh(d.T @ d / len(points))
    return c, evals[::-1].clip(min=0.0), evecs[:, ::-1]


def most_distinct_axis(variances: np.ndarray, gap_tol: float = 0.05) -> int:
    """Rank (0..2) of the variance farthest from the other two, relative to the largest; -1 when that
    gap is below ``gap_tol`` (no axis is defined). variances: (3,) descending."""
    scale = float(variances[0])
    if scale <= 0:
        return -1
    gaps = [min(abs(variances[i] - variances[j]) for j in range(3) if j != i) / scale for i in range(3)]
    k = int(np.argmax(gaps))
    return k if gaps[k] >= gap_tol else -1


def pose_error(T_E_O: np.ndarray, true_points: np.ndarray, gap_tol: float = 0.05) -> PoseErrorResult:
    """Error of the part frame ``T_E_O`` (4, 4) against the part's true points (M, 3), both in E (metres)."""
    T = np.asarray(T_E_O, np.float64)
    pts = np.asarray(true_points, np.float64)
    check_shape("pose_error T_E_O", T, (4, 4))
    check_shape("pose_error true_points", pts, (None, 3))
    if len(pts) < 3:
        raise ShapeError(f"pose_error: the truth needs at least 3 points, got {len(pts)}")
    c, var, axes = principal_axes(pts)
    mm = float(np.linalg.norm(T[:3, 3] - c)) * 1000.0
    k = most_distinct_axis(var, gap_tol)
    if k < 0:
        return PoseErrorResult(mm, float("nan"), -1)
    a = T[:3, k] / np.linalg.norm(T[:3, k])
    deg = float(np.degrees(np.arccos(np.clip(abs(float(a @ axes[:, k])), 0.0, 1.0))))
    return PoseErrorResult(mm, deg, k)
