"""The seven component interfaces, each with its contract. Plugins implement these.

Frames and units everywhere: metres, radians, seconds; ``T_a_b`` maps frame-b points to frame a;
W robot base, E end-effector (TCP), C camera (OpenCV axes), O part frame.

Error contract shared by all components: user-fixable problems raise subclasses of
:class:`gautoao_core.errors.GautoaoError` whose message says how to fix them; hardware methods
called before ``connect()`` raise :class:`~gautoao_core.errors.NotConnectedError`.
"""

from __future__ import annotations

import abc
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Literal

import numpy as np

from .errors import JointLimitError, NotConnectedError, ShapeError
from .types import ArmState, Frame, ImageInput, Intrinsics, MaskSet, PartAnswer, Prompts, check_shape

if TYPE_CHECKING:  # torch stays a lazy import: importing gautoao_core must not load it
    import torch

    from .capture import Capture
    from .truth import GroundTruthInfo


class Device(abc.ABC):
    """Lifecycle shared by hardware components: ``connect`` / ``disconnect`` / context manager.

    ``connect`` is idempotent; ``disconnect`` is safe to call twice and after a failed connect.
    """

    _connected: bool = False

    @property
    def is_connected(self) -> bool:
        return self._connected

    def connect(self) -> None:
        if not self._connected:
            self._connect()
            self._connected = True

    def disconnect(self) -> None:
        if self._connected:
            try:
                self._disconnect()
            finally:
                self._connected = False

    def require_connected(self) -> None:
        """Raise NotConnectedError naming the fix; call at the top of every device method."""
        if not self._connected:
            raise NotConnectedError(f"{type(self).__name__} is not connected; call connect() first "
                                    "(or use it as a context manager: `with device: ...`)")

    @abc.abstractmethod
    def _connect(self) -> None: ...

    @abc.abstractmethod
    def _disconnect(self) -> None: ...

    def __enter__(self) -> Device:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.disconnect()


class Camera(Device):
    """A static RGB-D camera.

    ``read()`` returns a :class:`~gautoao_core.types.Frame`: rgb uint8 HxWx3, depth float32 HxW in
    metres aligned to rgb (0/NaN = no reading), K 3x3 equal to ``intrinsics().K``, ``timestamp`` in
    seconds on the camera's clock, ``serial``. A camera that buffers frames should put the host
    arrival time (``time.monotonic()``) in ``frame.meta["t_host"]`` so the capture loop can skip
    frames exposed during a motion. Raises FrameTimeoutError when no frame arrives in
    ``timeout_s``, HardwareError on a device fault.
    """

    @abc.abstractmethod
    def intrinsics(self) -> Intrinsics:
        """Colour-stream intrinsics (requires connect)."""

    @abc.abstractmethod
    def read(self, timeout_s: float = 5.0) -> Frame:
        """Grab the next frame (requires connect)."""

    def T_W_C(self) -> np.ndarray | None:
        """Known camera pose in the robot base frame (simulation, calibrated rig), else None."""
        return None

    def ground_truth(self) -> GroundTruthInfo | None:
        """The held object's ground truth (part names of the label ids in ``Frame.labels``,
        synonyms, description, labelled tasks) when the source knows it (a simulation, a replayed
        labelled capture), else None (real cameras). The capture stage writes it as the capture's
        ``labels.json``; only the simulated models and the evaluation read it."""
        return None

    def depth_scale(self) -> float:
        """Metres per depth unit of the device's raw stream (RealSense default 0.001)."""
        return 0.001

    def serial(self) -> str:
        return ""


class Arm(Device):
    """A robot arm holding the object.

    ``state()`` gives T_W_E (4x4 float64, TCP in base frame), joint angles (radians) and a
    timestamp on the arm's clock. ``move_joints`` checks every target against ``joint_limits()``
    (and any workspace the plugin has) *before* moving and raises JointLimitError without moving
    when a target is outside; it blocks until the motion is done and raises ArmFaultError if the
    arm stops on its own (protective/emergency stop, lost connection). ``stop()`` halts motion.
    """

    #: Index of the wrist joint that turns the object (UR: wrist 3 = joint 5).
    wrist_joint: ClassVar[int] = 5

    @abc.abstractmethod
    def state(self) -> ArmState:
        """Current pose and joints (requires connect)."""

    @abc.abstractmethod
    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) joint limits in radians, each float64 (n_joints,)."""

    @abc.abstractmethod
    def _move_joints(self, q: np.ndarray, speed: float, acceleration: float) -> None:
        """Move to ``q`` after the checks in :meth:`move_joints` passed; block until done."""

    @abc.abstractmethod
    def stop(self) -> None:
        """Stop any motion now. Safe to call when idle."""

    def tool_model(self) -> dict[str, Any] | None:
        """The gripper's geometry in E as it holds the object (``gautoao_core.query.gripper`` format:
        oriented boxes), or None when unknown (the default). Stored with the capture; the two-stage
        query uses it to tell the gripper from what the fingers hold."""
        return None

    def check_target(self, q: np.ndarray) -> None:
        """Raise JointLimitError naming the joint when ``q`` is outside the limits."""
        lower, upper = self.joint_limits()
        q = np.asarray(q, dtype=np.float64)
        if q.shape != lower.shape:
            raise JointLimitError(f"joint target has {q.size} values, the arm has {lower.size} joints")
        if not np.all(np.isfinite(q)):
            raise JointLimitError(f"joint target contains NaN or inf: {q.tolist()}")
        bad = np.flatnonzero((q < lower) | (q > upper))
        if bad.size:
            j = int(bad[0])
            raise JointLimitError(
                f"joint {j} target {np.degrees(q[j]):.1f} deg is outside its limits "
                f"[{np.degrees(lower[j]):.1f}, {np.degrees(upper[j]):.1f}] deg; nothing was moved")

    def move_joints(self, q: Sequence[float] | np.ndarray, speed: float = 0.5, acceleration: float = 0.5) -> None:
        """Check limits, then move all joints to ``q`` (radians) at ``speed`` rad/s, ``acceleration`` rad/s^2."""
        self.require_connected()
        target = np.asarray(q, dtype=np.float64)
        self.check_target(target)
        self._move_joints(target, speed, acceleration)

    def move_wrist(self, angle: float, speed: float = 0.5, acceleration: float = 0.5) -> None:
        """Turn the wrist joint to the absolute ``angle`` (radians), other joints unchanged."""
        q = self.state().joints.copy()
        q[self.wrist_joint] = angle
        self.move_joints(q, speed, acceleration)


class Segmenter(abc.ABC):
    """Image (+ optional prompts) -> masks with scores at the levels subpart / part / whole.

    Returns a :class:`~gautoao_core.types.MaskSet` whose masks are bool (M, H, W) at the image size
    and scores float32 (M,) in [0, 1]. Levels may be empty (M = 0) but are always present.
    """

    @abc.abstractmethod
    def segment(self, image: ImageInput, prompts: Prompts | None = None) -> MaskSet: ...

    def identity(self) -> str:
        """A string that changes whenever outputs could change (model file, options): cache key."""
        return type(self).__name__


class FeatureExtractor(abc.ABC):
    """2D features of a family: ``clip`` (language-aligned) or ``dino`` (self-supervised).

    * ``embed_masks(image, masks bool (M,H,W)) -> float32 (M, dim)``, L2-normalised (clip family).
    * ``embed_text(texts) -> float32 (T, dim)``, L2-normalised (clip family).
    * ``dense(image) -> float32 (h, w, dim)`` at the model's own stride (dino family; clip models
      may raise NotImplementedError). Callers upsample to the image size.
    """

    family: ClassVar[Literal["clip", "dino"]]

    @property
    @abc.abstractmethod
    def dim(self) -> int: ...

    def embed_masks(self, image: ImageInput, masks: np.ndarray) -> np.ndarray:
        raise NotImplementedError(f"{type(self).__name__} ({self.family}) has no per-mask embeddings")

    def embed_text(self, texts: Sequence[str]) -> np.ndarray:
        raise NotImplementedError(f"{type(self).__name__} ({self.family}) has no text encoder")

    def dense(self, image: ImageInput) -> np.ndarray:
        raise NotImplementedError(f"{type(self).__name__} ({self.family}) has no dense features")

    def identity(self) -> str:
        """A string that changes whenever outputs could change (model file, options): cache key."""
        return type(self).__name__


@dataclass
class RasterOutput:
    """What a splatter returns (C cameras, H x W pixels, D channels, N Gaussians).

    colors: (C, H, W, D) alpha-blended channels plus ``(1 - alpha) * background``.
    depths: (C, H, W, 1) expected z-depth, ``sum(w_i z_i) / alpha`` (0 where alpha is 0).
    alphas: (C, H, W, 1) accumulated opacity.
    meta: what densification needs, with gsplat's key names: ``means2d`` (C, N, 2) pixel
    positions that receive gradients (call ``retain_grad()`` on it before backward), ``radii``
    (C, N, 2) int32 pixel radii (0 = culled), ``visible`` (C, N) bool, ``width``, ``height``,
    ``n_cameras``, and ``depths`` (C, N) camera-space z of each Gaussian.
    """

    colors: torch.Tensor
    depths: torch.Tensor
    alphas: torch.Tensor
    meta: dict[str, Any] = field(default_factory=dict)


class Splatter(abc.ABC):
    """Differentiable Gaussian rasteriser, modelled on ``gsplat.rasterization``.

    Arguments (torch tensors on :attr:`device`, float32): means (N, 3) in the world frame of the
    view matrices; quats (N, 4) wxyz, need not be normalised; scales (N, 3) linear (already
    exp-activated); opacities (N,) in [0, 1]; colors (N, D), any D >= 1; viewmats (C, 4, 4)
    world-to-camera, OpenCV axes; Ks (C, 3, 3); width, height in pixels. Gaussians with camera z
    outside [near_plane, far_plane] are culled. backgrounds: (C, D) or None (= zeros).
    Gradients flow to means, quats, scales, opacities and colors.
    """

    #: torch device string the backend computes on ("cpu" or "cuda").
    device: ClassVar[str] = "cpu"

    @abc.abstractmethod
    def rasterize(
        self,
        means: torch.Tensor,
        quats: torch.Tensor,
        scales: torch.Tensor,
        opacities: torch.Tensor,
        colors: torch.Tensor,
        viewmats: torch.Tensor,
        Ks: torch.Tensor,
        width: int,
        height: int,
        *,
        near_plane: float = 0.01,
        far_plane: float = 1e10,
        backgrounds: torch.Tensor | None = None,
    ) -> RasterOutput: ...

    #: Channels per render of the default :meth:`weighted_sums` (bounds the render's memory).
    weighted_sums_chunk: ClassVar[int] = 512

    @staticmethod
    def check_targets(targets: torch.Tensor, viewmats: torch.Tensor, width: int, height: int) -> None:
        """Raise ShapeError unless ``targets`` is (C, H, W, F) for these views (for :meth:`weighted_sums`)."""
        if targets.dim() != 4 or tuple(targets.shape[:3]) != (viewmats.shape[0], int(height), int(width)):
            raise ShapeError(f"targets must be (C, H, W, F) = ({viewmats.shape[0]}, {height}, {width}, F), "
                             f"got {tuple(targets.shape)}")

    def weighted_sums(
        self,
        means: torch.Tensor,
        quats: torch.Tensor,
        scales: torch.Tensor,
        opacities: torch.Tensor,
        targets: torch.Tensor,
        viewmats: torch.Tensor,
        Ks: torch.Tensor,
        width: int,
        height: int,
        *,
        near_plane: float = 0.01,
        far_plane: float = 1e10,
    ) -> torch.Tensor:
        """(N, F) per Gaussian: the sum over the pixels of the C views of its blending weight
        times ``targets`` (C, H, W, F) there; learning-free feature lifting. No gradient.

        This default needs only :meth:`rasterize`: the render is linear in ``colors``, so
        ``d sum(render(colors) * targets) / d colors`` is the wanted sum; it costs one render and
        its backward per :attr:`weighted_sums_chunk` channels. Backends may compute it directly
        (the ``cpu`` splatter does, in one forward pass).
        """
        import torch

        self.check_targets(targets, viewmats, width, height)
        n = means.shape[0]
        m, q, s, o = (t.detach() for t in (means, quats, scales, opacities))
        pieces = []
        for a in range(0, targets.shape[-1], self.weighted_sums_chunk):
            b = min(a + self.weighted_sums_chunk, targets.shape[-1])
            colors = torch.zeros(n, b - a, dtype=targets.dtype, device=targets.device, requires_grad=True)
            out = self.rasterize(m, q, s, o, colors, viewmats, Ks, width, height, near_plane=near_plane,
                                 far_plane=far_plane)
            (g,) = torch.autograd.grad((out.colors * targets[..., a:b]).sum(), colors)
            pieces.append(g)
        return torch.cat(pieces, dim=1) if pieces else targets.new_zeros((n, 0))


class PartSelector(abc.ABC):
    """(object phrase, task phrase) -> the single most task-relevant part of the object.

    ``vocabulary`` lists the object's known part names when they exist; an answer outside it may
    be rejected by the caller. Raises SelectionError when no usable answer can be given.
    """

    @abc.abstractmethod
    def select(self, object_phrase: str, task: str, vocabulary: Sequence[str] | None = None) -> PartAnswer: ...


@dataclass
class PoseEstimate:
    """A pose estimator's answer for V frames.

    T_E_C: float64 (V, 4, 4) camera-to-object transforms, OpenCV camera axes, metres (metric scale).
    Without arm data "E" is the estimator's own object-fixed frame, not the end-effector frame;
    ``report["frame"]`` says how its gauge was fixed. Rows of unregistered frames are NaN.
    registered: bool (V,). report: short JSON-able summary (counts, errors, scale, timings).
    """

    T_E_C: np.ndarray
    registered: np.ndarray
    report: dict[str, Any] = field(default_factory=dict)

    def validate(self, n_frames: int | None = None) -> PoseEstimate:
        """Check the documented layout (and that registered rows are finite); return self."""
        check_shape("PoseEstimate.T_E_C", self.T_E_C, (n_frames, 4, 4), np.float64)
        check_shape("PoseEstimate.registered", self.registered, (self.T_E_C.shape[0],), np.bool_)
        if not np.all(np.isfinite(self.T_E_C[self.registered])):
            raise ShapeError("PoseEstimate.T_E_C: a registered frame has a NaN or inf pose")
        return self


class PoseEstimator(abc.ABC):
    """Camera poses from the images of a capture that has no arm poses (structure from motion).

    ``estimate(capture, indices)`` poses the frames ``indices`` (default all) of a
    :class:`~gautoao_core.capture.Capture` read with ``require_poses=False``, using its images, its
    depth (for metric scale) and its masks (or depth validity) to ignore the static background,
    which moves relative to the held object. Returns a :class:`PoseEstimate` with one row per
    requested frame, in their order. Raises PoseEstimationError when too few frames register,
    MissingDependencyError when its package is missing.
    """

    @abc.abstractmethod
    def estimate(self, capture: Capture, indices: Sequence[int] | None = None) -> PoseEstimate: ...

    def identity(self) -> str:
        """A string that changes whenever outputs could change (package version, options)."""
        return type(self).__name__
