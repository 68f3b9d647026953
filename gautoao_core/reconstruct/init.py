"""Initial Gaussians from depth: every frame's masked depth back-projected into E, fused,
voxel-downsampled and coloured from the images (no random points); optionally with points on the
masks' sub-3-pixel structures, which the fusion's erosion drops (:mod:`.thin`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import GautoaoError
from ..geometry import backproject, transform_points
from .data import Views


@dataclass
class InitCloud:
    """points float32 (P, 3) in E, colors float32 (P, 3) in [0, 1], voxel (m), extent (m); max_scale
    float32 (P,) an upper bound on each point's initial scale (m, inf: none) or None; n_thin of the
    points are on thin structures (:mod:`.thin`), after the fused ones."""

    points: np.ndarray
    colors: np.ndarray
    voxel: float
    extent: float
    n_raw: int
    max_scale: np.ndarray | None = None
    n_thin: int = 0


def _erode(mask: np.ndarray) -> np.ndarray:
    """3x3 erosion: mask-edge pixels mix object and background depth, so they are not fused."""
    import cv2

    return cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0


def _voxel_keys(points: np.ndarray, voxel: float) -> np.ndarray:
    q = np.floor(points / voxel).astype(np.int64)
    q -= q.min(0)
    dims = q.max(0) + 1
    return (q[:, 0] * dims[1] + q[:, 1]) * dims[2] + q[:, 2]


def voxel_downsample(points: np.ndarray, colors: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """Mean point and mean colour per occupied voxel (deterministic order)."""
    keys = _voxel_keys(points, voxel)
    uniq, inv, counts = np.unique(keys, return_inverse=True, return_counts=True)
    out_p = np.zeros((len(uniq), 3))
    out_c = np.zeros((len(uniq), 3))
    np.add.at(out_p, inv, points)
    np.add.at(out_c, inv, colors)
    return out_p / counts[:, None], out_c / counts[:, None]


def fused_cloud(views: Views, T_E_C: np.ndarray | None = None, max_points: int = 12000,
                thin: bool = False) -> InitCloud:
    """Fuse the masked depth of all views in E; choose the smallest voxel that keeps <= max_points, but
    at least half the footprint of a pixel at the median depth. ``thin``: add points on the masks'
    structures under 3 px wide (:func:`.thin.thin_points`), which the erosion would delete."""
    T = views.T_E_C if T_E_C is None else T_E_C
    K = views.intrinsics.K
    pts, cols, zs = [], [], []
    for k in range(len(views)):
        p_c, vu = backproject(views.depth[k], K, _erode(views.mask[k]))
        zs.append(p_c[:, 2])
        pts.append(transform_points(T[k], p_c))
        cols.append(views.rgb[k][vu[:, 0], vu[:, 1]])
    points = np.concatenate(pts) if pts else np.zeros((0, 3))
    colors = np.concatenate(cols).astype(np.float64) if cols else np.zeros((0, 3))
    if len(points) < 4:
        raise GautoaoError(f"only {len(points)} masked pixels with valid depth in {len(views)} frames: cannot "
                           "initialise the Gaussians (check the masks and the depth of the capture)")
    lo, hi = np.percentile(points, 1, axis=0), np.percentile(points, 99, axis=0)
    extent = float(np.linalg.norm(hi - lo)) / 2 or 1e-3
    # Bisection on log(voxel) for the unique-voxel count, on a sample for speed.
    rng = np.random.default_rng(0)
    sample = points if len(points) <= 300_000 else points[rng.choice(len(points), 300_000, replace=False)]
    frac = len(points) / len(sample)
    lo_v, hi_v = extent * 1e-4, extent
    for _ in range(18):
        mid = np.sqrt(lo_v * hi_v)
        n = len(np.unique(_voxel_keys(sample, mid)))
        # A sample under-counts occupied voxels only at tiny voxel sizes; scale gently.
        est = n * (frac if mid < extent * 1e-3 else 1.0)
        if est > max_points:
            lo_v = mid
        else:
            hi_v = mid
    # Never below half a pixel's footprint: with fewer points than max_points the bisection runs down
    # to its floor, and the initial scales (bounded by the voxel) would start at a hundredth of a pixel,
    # which the antialiased rasteriser renders almost transparent (and no gradient grows them back).
    footprint = float(np.median(np.concatenate(zs))) / float(np.sqrt(K[0, 0] * K[1, 1]))
    voxel = max(hi_v, 0.5 * footprint)
    p, c = voxel_downsample(points, colors, voxel)
    cloud = InitCloud(p.astype(np.float32), np.clip(c, 0, 1).astype(np.float32), float(voxel), extent, len(points))
    return with_thin(cloud, views, T) if thin else cloud


def with_thin(cloud: InitCloud, views: Views, T_E_C: np.ndarray) -> InitCloud:
    """``cloud`` with the thin-structure points appended (their initial scale bounded by half a pixel)."""
    from .thin import thin_points

    tp = thin_points(views, T_E_C, cloud.points.astype(np.float64), covered_radius=0.5 * cloud.voxel)
    if not len(tp.points):
        return cloud
    bound = np.concatenate([np.full(len(cloud.points), np.inf, np.float32), tp.scales])
    return InitCloud(np.concatenate([cloud.points, tp.points]), np.concatenate([cloud.colors, tp.colors]),
                     cloud.voxel, cloud.extent, cloud.n_raw, bound, len(tp.points))
