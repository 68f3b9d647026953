"""Initial points on the structures the masks show but the eroded depth fusion drops.

The depth fusion (:func:`.init.fused_cloud`) erodes every mask by one pixel, because an edge pixel
mixes object and background depth. A structure under three pixels wide (a rod antenna, a needle)
is all edge: the erosion deletes it, no Gaussian starts there, and densification, which only
clones or splits existing Gaussians, never reaches it. Its pixels are the residue of a 3x3
opening (mask minus the opening), so a thick region keeps its init unchanged. Their depth is
trusted only where the point it gives lies inside the masks of the other views that see it
(a visual-hull check): a pixel whose depth is the background's lands behind the object and
outside most masks. The check allows ``tol_px`` of misregistration: the arm's poses put a one-pixel
structure up to a few pixels off its mask in another view (on the simulated radio's 0.5-0.8 px antenna,
the median share is 0.33 at 1 px and 0.94 at 4 px, against 1.0 for its body at 1 px), while a
background depth lands tens of pixels away.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import backproject, transform_points
from .data import Views


@dataclass
class ThinPoints:
    """points float32 (P, 3) in E, colors float32 (P, 3) in [0, 1], scales float32 (P,) metres: half a
    pixel's footprint at each point's depth, the initial size of a Gaussian on a sub-3-pixel structure."""

    points: np.ndarray
    colors: np.ndarray
    scales: np.ndarray

    @classmethod
    def empty(cls) -> ThinPoints:
        return cls(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32), np.zeros(0, np.float32))


def thin_pixels(mask: np.ndarray) -> np.ndarray:
    """bool (H, W): the mask's pixels outside its 3x3 opening, i.e. on structures under 3 px wide."""
    import cv2

    m = mask.astype(np.uint8)
    return (m > 0) & ~(cv2.morphologyEx(m, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8)) > 0)


def hull_share(points: np.ndarray, views: Views, T_E_C: np.ndarray, tol_px: int = 1) -> np.ndarray:
    """float (P,): of the views whose image a point (E, (P, 3)) projects into, the share that find it
    inside their mask grown by ``tol_px`` (NaN when no view sees it)."""
    import cv2

    K = views.intrinsics.K
    inside = np.zeros(len(points))
    seen = np.zeros(len(points))
    grow = np.ones((2 * tol_px + 1, 2 * tol_px + 1), np.uint8)
    for k in range(len(views)):
        T_C_E = np.linalg.inv(T_E_C[k])
        pc = transform_points(T_C_E, points)
        z = pc[:, 2]
        ok = z > 1e-6
        u = np.full(len(points), -1)
        v = np.full(len(points), -1)
        u[ok] = np.round(pc[ok, 0] / z[ok] * K[0, 0] + K[0, 2]).astype(int)
        v[ok] = np.round(pc[ok, 1] / z[ok] * K[1, 1] + K[1, 2]).astype(int)
        ok &= (u >= 0) & (u < views.width) & (v >= 0) & (v < views.height)
        mask = cv2.dilate(views.mask[k].astype(np.uint8), grow) > 0
        seen += ok
        inside[ok] += mask[v[ok], u[ok]]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(seen > 0, inside / np.maximum(seen, 1), np.nan)


def thin_points(views: Views, T_E_C: np.ndarray, covered: np.ndarray, covered_radius: float,
                min_hull_share: float = 0.8, tol_px: int = 4) -> ThinPoints:
    """Points on the masks' sub-3-pixel structures (module docstring), one per pixel footprint.

    covered (Q, 3): the points the fusion already has; a thin point within ``covered_radius`` of one
    adds nothing and is left out. min_hull_share: the share of the views seeing a point that must
    find it inside their mask grown by ``tol_px``."""
    from scipy.spatial import cKDTree

    from .init import voxel_downsample

    K = views.intrinsics.K
    f = float(np.sqrt(K[0, 0] * K[1, 1]))
    pts, cols, zs = [], [], []
    for k in range(len(views)):
        p_c, vu = backproject(views.depth[k], K, thin_pixels(views.mask[k]))
        pts.append(transform_points(T_E_C[k], p_c))
        cols.append(views.rgb[k][vu[:, 0], vu[:, 1]])
        zs.append(p_c[:, 2])
    if not pts or not sum(len(p) for p in pts):
        return ThinPoints.empty()
    points, colors, z = np.concatenate(pts), np.concatenate(cols).astype(np.float64), np.concatenate(zs)
    keep = hull_share(points, views, T_E_C, tol_px) >= min_hull_share
    if len(covered):
        keep &= cKDTree(covered).query(points)[0] > covered_radius
    if not keep.any():
        return ThinPoints.empty()
    points, colors, z = points[keep], colors[keep], z[keep]
    footprint = float(np.median(z)) / f  # one pixel across at the structures' depth
    p, c = voxel_downsample(points, colors, footprint)
    return ThinPoints(p.astype(np.float32), np.clip(c, 0, 1).astype(np.float32),
                      np.full(len(p), 0.5 * footprint, np.float32))
