"""Camera poses in the end-effector frame E, and their optional refinement by depth-to-model ICP.

With a static camera and the object rigid in E, ``T_E_C(i) = inv(T_W_E(i)) @ T_W_C`` (no
structure-from-motion). Kinematic and calibration errors are corrected, when asked, by
registering each frame's masked depth to the model fused from the other frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..capture import Capture
from ..errors import GautoaoError
from ..geometry import T_E_C_from_arm, backproject, invert, transform_points
from .config import PoseConfig
from .data import Views


def poses_from_capture(cap: Capture, indices: list[int]) -> np.ndarray:
    """float64 (V, 4, 4) T_E_C of the frames: recomputed from the arm when the sidecar has it."""
    out = []
    for i in indices:
        f = cap.frames[i]
        if f.T_W_E is not None and cap.T_W_C is not None:
            out.append(T_E_C_from_arm(f.T_W_E, cap.T_W_C))
        else:  # plain nerfstudio folder: the stored camera-to-object transform
            out.append(np.asarray(f.T_E_C, np.float64))
    if not out:
        raise GautoaoError("no frames to compute poses for")
    return np.stack(out)


@dataclass
class PoseCorrection:
    """How far refinement moved one frame's camera: centre shift (mm) and rotation (deg)."""

    name: str
    translation_mm: float
    rotation_deg: float
    fitness: float
    accepted: bool

    def as_dict(self) -> dict:
        return {"name": self.name, "translation_mm": round(self.translation_mm, 3),
                "rotation_deg": round(self.rotation_deg, 4), "fitness": round(self.fitness, 4),
                "accepted": self.accepted}


def correction_of(T_old: np.ndarray, T_new: np.ndarray) -> tuple[float, float]:
    """(camera-centre shift in mm, rotation angle in degrees) between two T_E_C."""
    dt = float(np.linalg.norm(T_new[:3, 3] - T_old[:3, 3])) * 1000.0
    R = T_new[:3, :3] @ T_old[:3, :3].T
    ang = float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0))))
    return dt, ang


def _frame_cloud(views: Views, k: int, voxel: float):
    import open3d as o3d

    pts, _ = backproject(views.depth[k], views.intrinsics.K, views.mask[k])
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    return pc.voxel_down_sample(voxel) if voxel > 0 else pc


def refine_icp(views: Views, T_E_C: np.ndarray, cfg: PoseConfig) -> tuple[np.ndarray, list[PoseCorrection]]:
    """Point-to-plane ICP of each frame against the others' fused cloud.

    Returns (refined T_E_C float64 (V, 4, 4), one PoseCorrection per frame, total over the rounds).
    A registration that moves a camera more than ``icp.max_correction_m`` or matches fewer than
    30% of the points is rejected (the pose is kept).
    """
    try:
        import open3d as o3d
    except ImportError as exc:  # pragma: no cover - open3d is a core dependency
        raise GautoaoError(f"pose refinement needs open3d ({exc})") from None
    T = np.array(T_E_C, dtype=np.float64)
    voxel = cfg.icp.max_distance_m / 3
    clouds = [_frame_cloud(views, k, voxel) for k in range(len(views))]
    fitness = np.zeros(len(views))
    accepted = np.ones(len(views), bool)
    reg = o3d.pipelines.registration
    for _ in range(cfg.icp.rounds):
        in_e = [np.asarray(c.points) @ T[k, :3, :3].T + T[k, :3, 3] for k, c in enumerate(clouds)]
        for k in range(len(views)):
            others = np.concatenate([p for j, p in enumerate(in_e) if j != k] or [np.zeros((0, 3))])
            if len(others) < 10 or len(clouds[k].points) < 10:
                accepted[k] = False
                continue
            target = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(others)).voxel_down_sample(voxel)
            target.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=3 * voxel * 3, max_nn=30))
            res = reg.registration_icp(clouds[k], target, cfg.icp.max_distance_m, T[k],
                                       reg.TransformationEstimationPointToPlane(),
                                       reg.ICPConvergenceCriteria(max_iteration=30))
            T_new = np.asarray(res.transformation)
            shift_mm, _ = correction_of(T[k], T_new)
            fitness[k] = res.fitness
            if res.fitness >= 0.3 and shift_mm / 1000.0 <= cfg.icp.max_correction_m:
                T[k] = T_new
            else:
                accepted[k] = False
        T = _fix_gauge(T_E_C, T, accepted)
    report = []
    for k in range(len(views)):
        dt, ang = correction_of(T_E_C[k], T[k])
        report.append(PoseCorrection(views.names[k], dt, ang, float(fitness[k]), bool(accepted[k])))
    return T, report


def _fix_gauge(T_old: np.ndarray, T_new: np.ndarray, accepted: np.ndarray) -> np.ndarray:
    """Remove the mean correction of the accepted frames.

    Registering every frame to the others leaves a common rigid motion of all frames (and of the
    model) unobserved; that motion would move the object away from the real end-effector frame,
    so the corrections are made to average to identity (E stays the arm's frame).
    """
    from scipy.spatial.transform import Rotation

    idx = np.flatnonzero(accepted)
    if len(idx) < 2:
        return T_new
    deltas = np.stack([T_new[k] @ invert(T_old[k]) for k in idx])  # in E: T_new = D @ T_old
    R_mean = Rotation.from_matrix(deltas[:, :3, :3]).mean().as_matrix()
    D = np.eye(4)
    D[:3, :3] = R_mean
    D[:3, 3] = deltas[:, :3, 3].mean(0)
    out = T_new.copy()
    out[idx] = invert(D)[None] @ T_new[idx]
    return out


def camera_centres(T_E_C: np.ndarray) -> np.ndarray:
    """(V, 3) camera centres in E."""
    return T_E_C[:, :3, 3].copy()


def world_to_camera(T_E_C: np.ndarray) -> np.ndarray:
    """(V, 4, 4) view matrices (E -> camera), what the splatter takes."""
    return np.stack([invert(T) for T in T_E_C])


__all__ = ["PoseCorrection", "camera_centres", "correction_of", "poses_from_capture", "refine_icp",
           "transform_points", "world_to_camera"]
