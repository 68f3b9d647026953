"""Rigid transforms and camera geometry (numpy, float64).

``T_a_b`` maps points of frame b into frame a; ``T_a_c = T_a_b @ T_b_c``.
"""

from __future__ import annotations

import numpy as np

from .types import check_shape

#: OpenCV camera axes (x right, y down, z forward) <-> OpenGL/nerfstudio (x right, y up, -z forward):
#: ``c2w_gl = c2w_cv @ CV_TO_GL`` (the matrix is its own inverse).
CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


def make_T(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """4x4 transform from a 3x3 rotation and a 3-vector translation."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(t, dtype=np.float64).reshape(3)
    return T


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform (exact for rotations, no general matrix inverse)."""
    R, t = T[:3, :3], T[:3, 3]
    return make_T(R.T, -R.T @ t)


def rotvec_to_matrix(rotvec: np.ndarray) -> np.ndarray:
    """Axis-angle vector (radians) -> 3x3 rotation (Rodrigues)."""
    v = np.asarray(rotvec, dtype=np.float64).reshape(3)
    theta = float(np.linalg.norm(v))
    if theta < 1e-12:
        return np.eye(3)
    k = v / theta
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(theta) * Kx + (1 - np.cos(theta)) * (Kx @ Kx)


def matrix_to_rotvec(R: np.ndarray) -> np.ndarray:
    """3x3 rotation -> axis-angle vector (radians), stable near 0 and pi."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(np.asarray(R, dtype=np.float64)).as_rotvec()


def ur_pose_to_T(pose: np.ndarray) -> np.ndarray:
    """UR TCP pose ``[x, y, z, rx, ry, rz]`` (metres, axis-angle in the base frame) -> T_W_E."""
    p = np.asarray(pose, dtype=np.float64).reshape(6)
    return make_T(rotvec_to_matrix(p[3:]), p[:3])


def T_to_ur_pose(T: np.ndarray) -> np.ndarray:
    """T_W_E -> UR TCP pose ``[x, y, z, rx, ry, rz]``."""
    return np.concatenate([T[:3, 3], matrix_to_rotvec(T[:3, :3])])


def rigidity_error(T: np.ndarray) -> float:
    """How far ``T`` is from a rigid transform: max of |R^T R - I|, |det R - 1|, |last row - 0001|.

    Returns inf for non-finite input.
    """
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        return float("inf")
    R = T[:3, :3]
    return float(max(np.abs(R.T @ R - np.eye(3)).max(), abs(np.linalg.det(R) - 1.0),
                     np.abs(T[3] - np.array([0.0, 0.0, 0.0, 1.0])).max()))


#: Largest rigidity error (see :func:`rigidity_error`) of a pose read from a file that counts as
#: float-precision noise: such a pose is accepted and replaced by :func:`nearest_rigid` (poses
#: stored as float32 by a tracker are off by ~1e-4); beyond it the pose is refused.
ORTHONORMAL_TOL = 1e-3


def nearest_rigid(T: np.ndarray) -> tuple[np.ndarray, float]:
    """(the rigid transform nearest to ``T``, the largest change of an entry).

    The rotation block becomes the nearest rotation in the Frobenius norm (U V^T of its SVD, with
    det +1), the last row 0 0 0 1; the translation is kept. Meant for ``T`` within
    :data:`ORTHONORMAL_TOL` of rigid (a reflection stays a rotation away from it).
    """
    T = np.asarray(T, dtype=np.float64)
    U, _, Vt = np.linalg.svd(T[:3, :3])
    if np.linalg.det(U @ Vt) < 0:
        U[:, -1] *= -1.0
    out = make_T(U @ Vt, T[:3, 3])
    return out, float(np.abs(out - T).max())


def T_E_C_from_arm(T_W_E: np.ndarray, T_W_C: np.ndarray) -> np.ndarray:
    """Camera pose in the end-effector frame for a static camera: ``inv(T_W_E) @ T_W_C``."""
    return invert(T_W_E) @ T_W_C


def backproject(depth: np.ndarray, K: np.ndarray, mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Pixels with valid depth -> camera-frame points.

    depth: float32 HxW metres (0/NaN invalid); K: 3x3; mask: optional bool HxW.
    Returns (points float64 (P, 3) in the camera frame, pixel indices int (P, 2) as (v, u)).
    """
    check_shape("depth", depth, (None, None))
    valid = np.isfinite(depth) & (depth > 0)
    if mask is not None:
        valid &= mask
    v, u = np.nonzero(valid)
    z = depth[v, u].astype(np.float64)
    x = (u - K[0, 2]) / K[0, 0] * z
    y = (v - K[1, 2]) / K[1, 1] * z
    return np.stack([x, y, z], axis=1), np.stack([v, u], axis=1)


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 transform to (P, 3) points."""
    return points @ T[:3, :3].T + T[:3, 3]


def project(points_cam: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Camera-frame (P, 3) points -> pixel (P, 2) xy (z must be > 0)."""
    z = points_cam[:, 2:3]
    return (points_cam[:, :2] / z) * np.array([K[0, 0], K[1, 1]]) + np.array([K[0, 2], K[1, 2]])


def raster_K(K: np.ndarray) -> np.ndarray:
    """Capture intrinsics in the rasteriser's pixel convention.

    Captures, the cameras and :func:`backproject` follow OpenCV and librealsense: the centre of
    pixel (u, v) is at (u, v). The splatters follow gsplat and the INRIA code: it is at
    (u + 0.5, v + 0.5). Passing a capture's K to a splatter unchanged renders every view half a
    pixel off, which blurs the fit and costs held-out PSNR; this shifts the principal point.
    """
    Kr = np.array(K, dtype=np.float64, copy=True)
    Kr[0, 2] += 0.5
    Kr[1, 2] += 0.5
    return Kr

