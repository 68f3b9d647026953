"""Writing a capture folder frame by frame, atomically, and resuming an interrupted one."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CaptureError
from ..geometry import CV_TO_GL, ORTHONORMAL_TOL, T_E_C_from_arm, nearest_rigid, rigidity_error
from ..truth import GroundTruthInfo
from ..types import ArmState, Frame, Intrinsics
from .commit import committed_frames, discard_uncommitted
from .files import atomic_write_json, atomic_write_png, depth_to_png
from .layout import FORMAT_VERSION, LABELS_INFO, SIDECAR, TRANSFORMS, frame_name
from .reader import read_capture


def rigid_or_refused(T: Any, what: str) -> np.ndarray:
    """A measured pose as the writer stores it: within ORTHONORMAL_TOL of rigid (float-precision
    data, e.g. a tracker's float32 poses) it is replaced by the nearest rigid transform, so the files
    hold rigid poses; beyond it the pose is refused."""
    M = np.asarray(T, dtype=np.float64)
    err = rigidity_error(M)
    if err > ORTHONORMAL_TOL:
        raise CaptureError(f"{what} is not a rigid transform (error {err:.2e} > {ORTHONORMAL_TOL:g}): {M.tolist()}")
    return M if err <= 1e-12 else nearest_rigid(M)[0]


class CaptureWriter:
    """Writes a capture folder frame by frame, atomically.

    intrinsics: colour-stream intrinsics; T_W_C: 4x4 static camera pose in the robot base frame;
    sources: plugins and options used (stored in the sidecar); ground_truth: written as
    ``labels.json`` when the frames carry ground-truth labels; start_joints: the arm's joints when the capture
    began (the capture loop plans its poses from them; a resumed capture keeps the stored ones).
    ``resume=True`` reopens an existing capture (its intrinsics and T_W_C must match), repairs what
    an interrupted write left (see :meth:`write_frame`) and continues after its last committed frame.
    """

    def __init__(self, root: str | Path, intrinsics: Intrinsics, T_W_C: np.ndarray, *,
                 depth_scale: float = 0.001, camera_serial: str = "", arm_serial: str = "",
                 sources: dict[str, Any] | None = None, ground_truth: GroundTruthInfo | None = None,
                 start_joints: Any = None, resume: bool = False) -> None:
        self.root = Path(root)
        self.intrinsics = intrinsics
        self.T_W_C = rigid_or_refused(T_W_C, "T_W_C")
        self.depth_scale = depth_scale
        self._frames_tf: list[dict[str, Any]] = []
        self._frames_raw: list[dict[str, Any]] = []
        self.start_joints = None if start_joints is None else np.asarray(start_joints, float).tolist()
        exists = (self.root / SIDECAR).exists() or (self.root / TRANSFORMS).exists()
        if exists and not resume:
            raise CaptureError(f"{self.root} already holds a capture; use --resume to continue it "
                               "or choose another output folder")
        if exists:
            self._reopen()
        else:
            self.root.mkdir(parents=True, exist_ok=True)
        if resume:
            discard_uncommitted(self.root, frame_name(self.n_frames))
        self._meta = {
            "format": "gautoao-capture", "version": FORMAT_VERSION, "T_W_C": self.T_W_C.tolist(),
            "depth_scale": depth_scale, "camera_serial": camera_serial, "arm_serial": arm_serial,
            "sources": sources or {},
        }
        if self.start_joints is not None:
            self._meta["start_joints"] = self.start_joints
        if ground_truth is not None:
            ground_truth.save(self.root / LABELS_INFO)
        self._labels = ground_truth is not None or (self.root / LABELS_INFO).exists()
        self._commit(self._frames_tf, self._frames_raw)

    def _reopen(self) -> None:
        tf_frames, raw_frames, meta = committed_frames(self.root)
        if tf_frames:  # frames to keep: they must be sound and from this camera
            cap = read_capture(self.root, verify="header")
            if cap.sidecar is None or cap.T_W_C is None:
                raise CaptureError(f"{self.root}: cannot resume a capture without its sidecar {SIDECAR}")
            if cap.intrinsics != self.intrinsics:
                raise CaptureError(f"{self.root}: cannot resume, the camera intrinsics differ from the existing "
                                   f"capture ({cap.intrinsics} vs {self.intrinsics})")
            if np.abs(cap.T_W_C - self.T_W_C).max() > 1e-9:
                raise CaptureError(f"{self.root}: cannot resume, T_W_C differs from the existing capture")
        if meta.get("start_joints") is not None:
            self.start_joints = meta["start_joints"]
        self._frames_tf, self._frames_raw = tf_frames, raw_frames

    @property
    def n_frames(self) -> int:
        """Frames committed (listed in transforms.json)."""
        return len(self._frames_tf)

    def frame_records(self) -> list[dict[str, Any]]:
        """The sidecar entries of the frames written so far (copies)."""
        return [dict(f) for f in self._frames_raw]

    def completed_targets(self) -> set[int]:
        """``target`` values of the frames written so far (the capture loop's pose indices)."""
        return {int(f["target"]) for f in self._frames_raw if "target" in f}

    def write_frame(self, frame: Frame, arm: ArmState, *, mask: np.ndarray | None = None,
                    extra: dict[str, Any] | None = None) -> int:
        """Write one frame and commit it. Returns its index.

        Order: the image files (rgb, depth, mask, labels; each atomic), then the sidecar with the
        frame's record, then ``transforms.json`` listing the frame: the commit record. Until that
        last rename the frame does not exist; a crash before it leaves at most image files of the
        next frame name and one sidecar record beyond the committed frames, which readers ignore
        and ``resume=True`` removes.
        """
        frame.validate()
        h, w = frame.rgb.shape[:2]
        if (w, h) != (self.intrinsics.width, self.intrinsics.height):
            raise CaptureError(f"frame is {w}x{h}, the capture is {self.intrinsics.width}x{self.intrinsics.height}")
        T_W_E = rigid_or_refused(arm.T_W_E, "arm pose T_W_E")
        idx = self.n_frames
        name = frame_name(idx)
        atomic_write_png(self.root / "images" / f"{name}.png", frame.rgb)
        atomic_write_png(self.root / "depth" / f"{name}.png", depth_to_png(frame.depth, self.depth_scale))
        entry: dict[str, Any] = {"file_path": f"images/{name}.png", "depth_file_path": f"depth/{name}.png"}
        if mask is not None:
            atomic_write_png(self.root / "masks" / f"{name}.png", (mask.astype(np.uint8) * 255))
            entry["mask_path"] = f"masks/{name}.png"
        if frame.labels is not None:
            atomic_write_png(self.root / "labels" / f"{name}.png", frame.labels)
        T_E_C = T_E_C_from_arm(T_W_E, self.T_W_C)
        entry["transform_matrix"] = (T_E_C @ CV_TO_GL).tolist()
        raw = {"name": name, "T_W_E": T_W_E.tolist(), "joints": np.asarray(arm.joints, float).tolist(),
               "t_cam": float(frame.timestamp), "t_arm": float(arm.timestamp), **(extra or {})}
        self._commit(self._frames_tf + [entry], self._frames_raw + [raw])
        return idx

    def _commit(self, frames_tf: list[dict[str, Any]], frames_raw: list[dict[str, Any]]) -> None:
        """Write the sidecar, then transforms.json (the commit record); the lists count once both are written."""
        k = self.intrinsics
        tf = {"camera_model": "OPENCV", "fl_x": k.fx, "fl_y": k.fy, "cx": k.cx, "cy": k.cy, "w": k.width,
              "h": k.height, "k1": k.distortion[0], "k2": k.distortion[1], "p1": k.distortion[2],
              "p2": k.distortion[3], "depth_unit_scale_factor": self.depth_scale, "frames": frames_tf}
        atomic_write_json(self.root / SIDECAR, {**self._meta, "frames": frames_raw})
        atomic_write_json(self.root / TRANSFORMS, tf)
        self._frames_tf, self._frames_raw = frames_tf, frames_raw

