"""Replay camera and arm (see the package docstring for how they work together)."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import numpy as np

from gautoao_core.capture import Capture, read_capture
from gautoao_core.errors import CaptureError, FrameTimeoutError, HardwareError
from gautoao_core.interfaces import Arm, Camera
from gautoao_core.truth import GroundTruthInfo
from gautoao_core.types import ArmState, Frame, Intrinsics

# Connected replay arms by resolved capture folder, so a replay camera on the same folder can
# deliver the frame recorded at the arm's pose. Guarded by a lock; entries live while connected.
_ARMS: dict[Path, ReplayArm] = {}
_LOCK = threading.Lock()


def _open(path: Path) -> Capture:
    try:
        return read_capture(path, verify="header")
    except CaptureError as exc:
        raise HardwareError(f"replay: cannot open capture folder {path}: {exc}") from None


class ReplayCamera(Camera):
    """Frames of a capture folder; ``read()`` returns them in order (or at the replay arm's pose)."""

    def __init__(self, o: Any) -> None:
        self.o = o
        self._cap: Capture | None = None
        self._next = 0

    def _connect(self) -> None:
        self._cap = _open(Path(self.o.path))
        self._next = 0

    def _disconnect(self) -> None:
        self._cap = None

    @property
    def capture(self) -> Capture:
        self.require_connected()
        assert self._cap is not None
        return self._cap

    def intrinsics(self) -> Intrinsics:
        return self.capture.intrinsics

    def depth_scale(self) -> float:
        return self.capture.depth_scale

    def serial(self) -> str:
        return str((self.capture.sidecar or {}).get("camera_serial", ""))

    def T_W_C(self) -> np.ndarray | None:
        return None if self._cap is None or self._cap.T_W_C is None else self._cap.T_W_C.copy()

    def ground_truth(self) -> GroundTruthInfo | None:
        return None if self._cap is None else self._cap.ground_truth

    def _linked_arm(self) -> ReplayArm | None:
        if not self.o.follow_arm:
            return None
        with _LOCK:
            arm = _ARMS.get(Path(self.o.path).resolve())
        return arm if arm is not None and arm.is_connected and arm.current is not None else None

    def read(self, timeout_s: float = 5.0) -> Frame:
        cap = self.capture
        arm = self._linked_arm()
        if arm is not None:
            i = arm.current
            if i is None or i < 0:
                raise FrameTimeoutError(f"replay: {cap.root} has no frame recorded at the arm's current pose "
                                        "(the pose was dropped when the capture was made, or capture.trajectory "
                                        "differs from the one it was made with)")
        else:
            if self._next >= len(cap):
                if not self.o.loop:
                    raise FrameTimeoutError(f"replay: all {len(cap)} frames of {cap.root} were delivered "
                                            "(set loop: true to start again)")
                self._next = 0
            i = self._next
            self._next += 1
        frame = cap.load_frame(i)
        frame.meta["replay_index"] = i
        return frame


class ReplayArm(Arm):
    """Recorded arm poses of a capture folder.

    Before the first move it reports the recorded start joints (``q0``) so the capture loop plans
    the same targets. A move to the target of recorded frame i makes it report that frame's T_W_E,
    joints and arm timestamp; a move to a target with no recorded frame reports the commanded
    joints with the last pose and sets :attr:`current` to -1 (the camera then has no frame).
    """

    def __init__(self, o: Any) -> None:
        self.o = o
        self._cap: Capture | None = None
        self.current: int | None = None
        self._q: np.ndarray | None = None
        self._T: np.ndarray | None = None
        self._t = 0.0
        self.moves = 0

    def _connect(self) -> None:
        cap = _open(Path(self.o.path))
        if cap.sidecar is None or not cap.frames or cap.frames[0].T_W_E is None:
            raise HardwareError(f"replay arm: {cap.root} has no recorded arm poses (no gautoao_capture.json sidecar)")
        self._cap = cap
        first = cap.frames[0]
        self._q = np.asarray(first.extra.get("q0", first.joints), dtype=np.float64).copy()
        self._T = np.asarray(first.T_W_E, dtype=np.float64).copy()
        self._t = float(first.t_arm or 0.0)
        self.current = None
        with _LOCK:
            _ARMS[Path(self.o.path).resolve()] = self

    def _disconnect(self) -> None:
        with _LOCK:
            key = Path(self.o.path).resolve()
            if _ARMS.get(key) is self:
                del _ARMS[key]
        self._cap = None
        self.current = None

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        n = 6 if self._q is None else self._q.size
        lim = np.radians(self.o.limit_deg)
        return np.full(n, -lim), np.full(n, lim)

    def state(self) -> ArmState:
        self.require_connected()
        assert self._q is not None and self._T is not None
        return ArmState(self._T.copy(), self._q.copy(), self._t)

    def _find(self, q: np.ndarray) -> int | None:
        assert self._cap is not None
        for f in self._cap.frames:
            rec = f.extra.get("q_target")
            ref = np.asarray(rec if rec is not None else f.joints, dtype=np.float64)
            if ref.shape == q.shape and np.abs(ref - q).max() <= self.o.match_tol_rad:
                return f.index
        return None

    def _move_joints(self, q: np.ndarray, speed: float, acceleration: float) -> None:
        assert self._cap is not None
        self.moves += 1
        i = self._find(q)
        if i is None:
            self.current = -1
            self._q = q.copy()
            return
        f = self._cap.frames[i]
        self.current = i
        self._q = np.asarray(f.joints, dtype=np.float64).copy()
        self._T = np.asarray(f.T_W_E, dtype=np.float64).copy()
        self._t = float(f.t_arm or 0.0)

    def stop(self) -> None:
        """Nothing moves; safe to call at any time."""
