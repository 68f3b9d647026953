"""Plain data types that cross plugin boundaries.

Conventions (see docs/architecture.md): metres, radians, seconds; ``T_a_b`` maps points of frame
b into frame a; camera axes are OpenCV (x right, y down, z forward); images are uint8 RGB HxWx3;
depth is float32 metres HxW with 0 or NaN meaning "no reading".
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from .errors import ShapeError

if TYPE_CHECKING:
    from .truth import GroundTruth

Kind = Literal["camera", "arm", "segmenter", "feature_extractor", "splatter", "part_selector", "pose_estimator"]
KINDS: tuple[Kind, ...] = ("camera", "arm", "segmenter", "feature_extractor", "splatter", "part_selector",
                           "pose_estimator")

Level = Literal["subpart", "part", "whole"]
#: The three LangSplat mask granularities, finest first.
LEVELS: tuple[Level, ...] = ("subpart", "part", "whole")


def check_shape(name: str, array: Any, shape: tuple[int | None, ...], dtype: Any = None) -> None:
    """Raise :class:`ShapeError` unless ``array`` has ``shape`` (None = any size) and ``dtype``."""
    actual = tuple(getattr(array, "shape", ()))
    ok = len(actual) == len(shape) and all(s is None or s == a for s, a in zip(shape, actual, strict=False))  # lengths checked first
    if not ok:
        want = "x".join("?" if s is None else str(s) for s in shape)
        raise ShapeError(f"{name}: expected shape {want}, got {'x'.join(map(str, actual)) or 'scalar'}")
    if dtype is not None and getattr(array, "dtype", None) != np.dtype(dtype):
        raise ShapeError(f"{name}: expected dtype {np.dtype(dtype)}, got {getattr(array, 'dtype', type(array))}")


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of a colour stream (depth is aligned to it), OpenCV convention."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    #: Brown-Conrady ``(k1, k2, p1, p2)``, as nerfstudio's transforms.json stores them.
    distortion: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    @property
    def K(self) -> np.ndarray:
        """3x3 float64 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def scaled(self, width: int, height: int) -> Intrinsics:
        """The same camera resampled to ``width`` x ``height`` pixels (pixel centres at integer
        coordinates, so the principal point maps as ``(c + 0.5) * s - 0.5``)."""
        sx, sy = width / self.width, height / self.height
        return Intrinsics(width, height, self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5,
                          (self.cy + 0.5) * sy - 0.5, self.distortion)


@dataclass
class Frame:
    """One RGB-D frame as a camera delivers it.

    rgb: uint8 HxWx3. depth: float32 HxW metres, aligned to rgb, 0/NaN = no reading.
    K: 3x3 float64. timestamp: seconds on the camera's clock. serial: device serial number.
    labels: optional uint8 HxW ground truth (:mod:`gautoao_core.truth`: 0 background, 1 gripper,
    10 + k part k); only simulated or annotated sources fill it.
    """

    rgb: np.ndarray
    depth: np.ndarray
    K: np.ndarray
    timestamp: float
    serial: str = ""
    labels: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def validate(self) -> Frame:
        """Check the documented layout; return self."""
        check_shape("Frame.rgb", self.rgb, (None, None, 3), np.uint8)
        h, w = self.rgb.shape[:2]
        check_shape("Frame.depth", self.depth, (h, w), np.float32)
        check_shape("Frame.K", self.K, (3, 3))
        if self.labels is not None:
            check_shape("Frame.labels", self.labels, (h, w), np.uint8)
        return self


@dataclass
class ArmState:
    """Arm state at one instant.

    T_W_E: 4x4 float64 pose of the end-effector (TCP) in the robot base frame W.
    joints: float64 (n_joints,) radians. timestamp: seconds on the arm's clock.
    """

    T_W_E: np.ndarray
    joints: np.ndarray
    timestamp: float


@dataclass
class Prompts:
    """Optional segmenter prompts in pixel coordinates of the image.

    points: float (P, 2) xy; point_labels: int (P,) 1 = foreground, 0 = background;
    box: (x0, y0, x1, y1) or None.
    """

    points: np.ndarray | None = None
    point_labels: np.ndarray | None = None
    box: tuple[float, float, float, float] | None = None


@dataclass
class LevelMasks:
    """Masks of one granularity. masks: bool (M, H, W); scores: float32 (M,) in [0, 1]."""

    masks: np.ndarray
    scores: np.ndarray

    def __len__(self) -> int:
        return int(self.masks.shape[0])


@dataclass
class MaskSet:
    """The segmenter's answer: masks at the three levels ``subpart``, ``part``, ``whole``."""

    levels: dict[str, LevelMasks]

    def validate(self, height: int, width: int) -> MaskSet:
        if set(self.levels) != set(LEVELS):
            raise ShapeError(f"MaskSet: expected levels {list(LEVELS)}, got {sorted(self.levels)}")
        for name, lm in self.levels.items():
            check_shape(f"MaskSet[{name}].masks", lm.masks, (None, height, width), np.bool_)
            check_shape(f"MaskSet[{name}].scores", lm.scores, (lm.masks.shape[0],))
        return self


@dataclass
class ImageInput:
    """What a segmenter or feature extractor sees of a frame.

    rgb: uint8 HxWx3, all a real model uses. ``truth``: the view's ground truth
    (:class:`gautoao_core.truth.GroundTruth`) when the capture has labels, for the *simulated*
    models only, which derive their output from it; real plugins must ignore it.
    """

    rgb: np.ndarray
    truth: GroundTruth | None = None


@dataclass
class PartAnswer:
    """A part selector's answer: the part phrase, the raw text it came from, who answered."""

    part: str
    raw: str = ""
    source: str = ""
