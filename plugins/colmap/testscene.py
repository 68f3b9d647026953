"""A rendered stand-in capture with known poses, for testing and benchmarking pose estimators.

A named stand-in, not a real object: a box with a sphere on top, covered in a view-consistent
random texture (trilinear value noise of the surface point, 3 and 8 mm blotches) so that SIFT
finds features, turning in front of a static camera (360/n degrees per frame about E's z axis with
a small tilt); behind it a textured wall, static in W, that moves relative to the object and must
be kept out of the SfM by the mask. Depth is exact at pixel centres (no reading on the wall), the
colour is supersampled. numpy + scipy only.

:func:`pose_errors` compares estimated poses with the truth after the alignment the estimate
cannot fix (its frame is not E): the rotation from the orientations, then scale and translation
from the camera centres.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from gautoao_core.capture import SIDECAR, TRANSFORMS, CaptureWriter
from gautoao_core.geometry import make_T, rotvec_to_matrix
from gautoao_core.truth import GroundTruthInfo, part_label
from gautoao_core.types import ArmState, Frame, Intrinsics

#: Default image size and frame count (15 degrees between views).
W, H, N_FRAMES = 320, 240, 24
SS = 2  # supersampling of the colour (per axis)
BOX_C, BOX_H = np.array([0.0, 0.0, 0.11]), np.array([0.04, 0.03, 0.05])
SPH_C, SPH_R = np.array([0.0, 0.0, 0.185]), 0.028


# ----------------------------------------------------------------------------- the stand-in object
_RNG = np.random.default_rng(12345)
#: Random lattices (values in [0, 1]) sampled trilinearly: a view-consistent texture of the surface point.
_OBJ_LO, _OBJ_CELLS = np.array([-0.07, -0.07, 0.0]), ((0.003, 52), (0.008, 20), (0.04, 6))
_OBJ_GRIDS = [_RNG.random((n, n, 2 * n)) for _, n in _OBJ_CELLS]
_WALL_GRID = _RNG.random((128, 128))


def _sample(grid: np.ndarray, coords: np.ndarray) -> np.ndarray:
    from scipy.ndimage import map_coordinates

    return map_coordinates(grid, coords.T, order=1, mode="grid-wrap")


def _texture(p: np.ndarray) -> np.ndarray:
    """Object colour (N, 3) at surface points (N, 3) in E: high-contrast 3 and 8 mm blotches with a
    slow tint (what SIFT needs), the same from every view."""
    (c0, _), (c1, _), (c2, _) = _OBJ_CELLS
    q = p - _OBJ_LO
    g = 0.6 * _sample(_OBJ_GRIDS[0], q / c0) + 0.4 * _sample(_OBJ_GRIDS[1], q / c1)
    g = 0.5 + 0.5 * np.tanh(8.0 * (g - 0.5))
    tint = 0.6 + 0.4 * np.stack([_sample(_OBJ_GRIDS[2], q / c2 + k * 1.7) for k in range(3)], 1)
    return np.clip(0.05 + 0.9 * g[:, None] * tint, 0, 1)


def _wall_texture(xz: np.ndarray) -> np.ndarray:
    """Grey blotches (8 mm) of the static wall at plane coordinates (N, 2)."""
    g = _sample(_WALL_GRID, xz / 0.008)
    return np.repeat((0.1 + 0.8 * (0.5 + 0.5 * np.tanh(6.0 * (g - 0.5))))[:, None], 3, axis=1)


def _raycast(o: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Ray origin (3,), directions (N, 3) with unit z in the camera: z-depth of the first hit (inf none)."""
    inv = 1.0 / np.where(np.abs(d) < 1e-12, 1e-12, d)
    t1, t2 = (BOX_C - BOX_H - o) * inv, (BOX_C + BOX_H - o) * inv
    tn, tf = np.minimum(t1, t2).max(1), np.maximum(t1, t2).min(1)
    t_box = np.where((tf >= tn) & (tn > 0), tn, np.inf)
    oc = o - SPH_C
    a, b, c = (d * d).sum(1), 2 * d @ oc, oc @ oc - SPH_R ** 2
    disc = b * b - 4 * a * c
    t_sph = np.where(disc > 0, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), np.inf)
    return np.minimum(t_box, np.where(t_sph > 0, t_sph, np.inf))


def _rays(intr: Intrinsics, ss: int) -> np.ndarray:
    v, u = np.mgrid[:intr.height * ss, :intr.width * ss].astype(np.float64)
    u, v = (u + 0.5) / ss - 0.5, (v + 0.5) / ss - 0.5  # pixel (u, v) centred on (u, v)
    return np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], -1).reshape(-1, 3)


def _render(T_E_C: np.ndarray, T_W_C: np.ndarray, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """rgb float (H, W, 3) (SS x SS supersampled), depth float32 (H, W) z metres, mask bool (H, W)."""
    o = T_E_C[:3, 3]
    d_c = _rays(intr, SS)
    d_e = d_c @ T_E_C[:3, :3].T
    t = _raycast(o, d_e)
    hit = np.isfinite(t)
    rgb = np.zeros((len(t), 3))
    rgb[hit] = _texture(o + d_e[hit] * t[hit, None])
    d_w, o_w = d_c[~hit] @ T_W_C[:3, :3].T, T_W_C[:3, 3]
    wall = o_w + d_w * ((0.35 - o_w[1]) / d_w[:, 1])[:, None]  # wall at y = 0.35 m in W, static
    rgb[~hit] = _wall_texture(wall[:, [0, 2]])
    rgb = rgb.reshape(intr.height, SS, intr.width, SS, 3).mean((1, 3))
    t = _raycast(o, _rays(intr, 1) @ T_E_C[:3, :3].T).reshape(intr.height, intr.width)
    hit = np.isfinite(t)  # the wall gives no depth reading (beyond the depth range)
    return rgb, np.where(hit, t, 0.0).astype(np.float32), hit


def write_textured_capture(root: str | Path, n: int = N_FRAMES, seed: int = 0,
                           stop: int | None = None) -> tuple[Path, np.ndarray]:
    """A capture of the object turning by 360/n deg per frame (with a tilt); only the first ``stop``
    frames when given. Returns (root, true T_E_C float64 (frames, 4, 4)), OpenCV axes."""
    root = Path(root)
    rng = np.random.default_rng(seed)
    intr = Intrinsics(W, H, 300.0, 300.0, (W - 1) / 2, (H - 1) / 2)
    T_W_C = make_T(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]), [0.0, -0.22, 0.13])
    writer = CaptureWriter(root, intr, T_W_C, ground_truth=GroundTruthInfo(object="textured box", parts={part_label(0): "box"}))
    truth = []
    for i in range(n if stop is None else min(stop, n)):
        angle, tilt = 2 * np.pi * i / n, 0.3 * np.sin(4 * np.pi * i / n)
        T_W_E = make_T(rotvec_to_matrix([tilt, 0, 0]) @ rotvec_to_matrix([0, 0, angle]), [0, 0, 0])
        T_E_C = np.linalg.inv(T_W_E) @ T_W_C
        rgb, depth, mask = _render(T_E_C, T_W_C, intr)
        img = np.clip(np.round((rgb + rng.normal(0, 0.004, rgb.shape)) * 255), 0, 255).astype(np.uint8)
        labels = np.where(mask, 10, 0).astype(np.uint8)
        writer.write_frame(Frame(rgb=img, depth=depth, K=intr.K, timestamp=float(i), labels=labels),
                           ArmState(T_W_E=T_W_E, joints=np.zeros(6), timestamp=float(i)), mask=mask)
        truth.append(T_E_C)
    return root, np.stack(truth)


def strip_poses(root: str | Path, keep_frames: list[int] | None = None) -> None:
    """Make ``root`` a capture without arm data: no transform_matrix, no sidecar (in place)."""
    root = Path(root)
    tf = json.loads((root / TRANSFORMS).read_text())
    frames = tf["frames"] if keep_frames is None else [tf["frames"][i] for i in keep_frames]
    for f in frames:
        f.pop("transform_matrix")
    tf["frames"] = frames
    (root / TRANSFORMS).write_text(json.dumps(tf, indent=1))
    (root / SIDECAR).unlink(missing_ok=True)


def pose_errors(T_est: np.ndarray, T_true: np.ndarray) -> dict[str, float]:
    """Errors of estimated camera-to-object poses (V, 4, 4) against the truth, both OpenCV axes.

    The estimate's frame differs from the truth's by a rotation, a translation and (if the scale
    were wrong) a scale: the rotation is the chordal mean of R_true R_est^T (orientations pin it
    down even when the camera centres are nearly collinear), the scale and translation are the
    least-squares fit of the rotated centres. Returns centre errors (mm) with that scale and with
    scale 1 (metric check), rotation errors (deg) and the fitted scale.
    """
    from scipy.spatial.transform import Rotation

    R = Rotation.from_matrix(np.einsum("nij,nkj->nik", T_true[:, :3, :3], T_est[:, :3, :3])).mean().as_matrix()
    rel = np.einsum("ij,njk->nik", R, T_est[:, :3, :3])
    cos = (np.einsum("nij,nij->n", rel, T_true[:, :3, :3]) - 1) / 2  # trace(rel^T true)
    rot = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    c_est, c_true = T_est[:, :3, 3] @ R.T, T_true[:, :3, 3]
    d_est, d_true = c_est - c_est.mean(0), c_true - c_true.mean(0)
    scale = float((d_est * d_true).sum() / (d_est ** 2).sum())
    err = np.linalg.norm(scale * d_est - d_true, axis=1)
    err1 = np.linalg.norm(d_est - d_true, axis=1)
    return {"centre_err_max_mm": float(err.max() * 1000), "centre_err_mean_mm": float(err.mean() * 1000),
            "centre_err_max_mm_metric": float(err1.max() * 1000), "rot_err_max_deg": float(rot.max()),
            "rot_err_mean_deg": float(rot.mean()), "scale": scale}
