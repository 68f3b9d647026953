"""The capture folder's names and its in-memory form (:class:`Capture`, one :class:`CaptureFrame` per frame)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CaptureError
from ..geometry import nearest_rigid, rigidity_error
from ..truth import GroundTruthInfo
from ..types import Frame, Intrinsics
from .files import depth_from_png, read_png

TRANSFORMS = "transforms.json"
SIDECAR = "gautoao_capture.json"
LABELS_INFO = "labels.json"
#: Key of transforms.json that records where the poses of a ``gautoao capture poses`` output came from.
POSE_SOURCE_KEY = "gautoao_pose_source"
FORMAT_VERSION = 1
#: Allowed deviation from a rigid transform (rotation orthonormality, det, last row) of an estimated
#: pose written by write_posed_capture; measured poses get geometry.ORTHONORMAL_TOL (see
#: writer.rigid_or_refused and Capture.pose_correction).
RIGID_TOL = 1e-4
#: Allowed disagreement between transforms.json and inv(T_W_E) @ T_W_C from the sidecar (m / unitless).
CONSISTENCY_TOL = 1e-5
#: Folders that hold one PNG per frame.
FRAME_FOLDERS = ("images", "depth", "masks", "labels")


def frame_name(index: int) -> str:
    return f"frame_{index:05d}"


@dataclass
class CaptureFrame:
    """One frame of a capture: file paths (absolute), poses and timestamps.

    T_E_C: 4x4 camera pose in the object/end-effector frame, OpenCV axes; None only for a frame
    without a pose, read with ``read_capture(..., require_poses=False)``.
    T_W_E, joints, t_cam, t_arm: from the sidecar (None for plain nerfstudio folders).
    """

    index: int
    name: str
    rgb_path: Path
    depth_path: Path | None
    T_E_C: np.ndarray | None
    mask_path: Path | None = None
    label_path: Path | None = None
    T_W_E: np.ndarray | None = None
    joints: np.ndarray | None = None
    t_cam: float | None = None
    t_arm: float | None = None
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass
class Capture:
    """A validated capture folder. Images load lazily with the ``load_*`` methods."""

    root: Path
    intrinsics: Intrinsics
    frames: list[CaptureFrame]
    depth_scale: float = 0.001
    T_W_C: np.ndarray | None = None
    sidecar: dict[str, Any] | None = None
    #: ``labels.json``: the ground truth of a labelled capture (simulated), else None.
    ground_truth: GroundTruthInfo | None = None
    #: ``transforms.json[POSE_SOURCE_KEY]`` of a capture posed by ``gautoao capture poses`` (its poses
    #: are in the estimator's object frame, not E), else None.
    pose_source: dict[str, Any] | None = None
    #: Largest entry change made by re-orthonormalising the poses (0: all were rigid); set on creation.
    pose_correction: float = 0.0
    #: Sidecar records beyond the committed frames (0, or 1 after a crash between the two JSON
    #: writes of a frame); they are not frames, and ``--resume`` removes them.
    uncommitted: int = 0

    def __post_init__(self) -> None:
        # Poses within ORTHONORMAL_TOL (float-precision data) become exactly rigid here, after the
        # reader compared them as stored, so downstream code may invert them by transposing.
        def fix(T: np.ndarray | None) -> np.ndarray | None:
            if T is None or rigidity_error(T) <= 1e-12:  # rigid to double precision: kept bit for bit
                return T
            out, change = nearest_rigid(T)
            self.pose_correction = max(self.pose_correction, change)
            return out

        self.T_W_C = fix(self.T_W_C)
        for f in self.frames:
            f.T_E_C, f.T_W_E = fix(f.T_E_C), fix(f.T_W_E)

    def __len__(self) -> int:
        return len(self.frames)

    @property
    def has_arm_poses(self) -> bool:
        return self.sidecar is not None

    @property
    def has_poses(self) -> bool:
        """Every frame has a camera pose (always true for a capture read with require_poses=True)."""
        return all(f.T_E_C is not None for f in self.frames)

    def pose(self, i: int) -> np.ndarray:
        """(4, 4) T_E_C of frame ``i``; CaptureError for a frame without one (``require_poses=False``)."""
        T = self.frames[i].T_E_C
        if T is None:
            raise CaptureError(f"{self.root}: frame {self.frames[i].name} has no camera pose; "
                               "give it one with `gautoao capture poses`")
        return T

    def poses(self) -> np.ndarray:
        """(V, 4, 4) T_E_C of every frame (see :meth:`pose`)."""
        return np.stack([self.pose(i) for i in range(len(self.frames))]) if self.frames else np.zeros((0, 4, 4))

    def load_rgb(self, i: int) -> np.ndarray:
        return read_png(self.frames[i].rgb_path, color=True)

    def load_depth(self, i: int) -> np.ndarray:
        """float32 metres HxW (0 = no reading); zeros if the frame has no depth file."""
        p = self.frames[i].depth_path
        if p is None:
            return np.zeros((self.intrinsics.height, self.intrinsics.width), np.float32)
        return depth_from_png(read_png(p, color=False), self.depth_scale)

    def load_mask(self, i: int) -> np.ndarray | None:
        p = self.frames[i].mask_path
        return None if p is None else read_png(p, color=False) > 127

    def load_labels(self, i: int) -> np.ndarray | None:
        p = self.frames[i].label_path
        return None if p is None else read_png(p, color=False).astype(np.uint8)

    def load_frame(self, i: int) -> Frame:
        """The frame as a camera would deliver it (used by the replay camera)."""
        f = self.frames[i]
        return Frame(rgb=self.load_rgb(i), depth=self.load_depth(i), K=self.intrinsics.K,
                     timestamp=float(f.t_cam or 0.0),
                     serial=str((self.sidecar or {}).get("camera_serial", "")), labels=self.load_labels(i))

