"""The capture loop: move -> wait until steady -> grab -> keep the best-matched frame -> record.

Clock matching: the arm and the camera each stamp data with their own clock, and the two clocks
have unknown offsets. Both device timestamps are stored, but frames are matched on the *host*
clock (``time.monotonic`` when each sample arrived): after a motion ends, the arm is polled until
it is steady; the steady instant on the host clock is the pose time, and among the frames grabbed
afterwards the one that arrived nearest to it is kept. Frames that arrived before the steady
instant (possibly exposed during motion) are never used: a camera that buffers frames reports the
host arrival time of each frame in ``frame.meta["t_host"]`` (``time.monotonic`` seconds), and
frames stamped before the pose time are skipped; without it, the return time of ``read()`` is the
arrival time.

Faults: an arm fault (protective/emergency stop, lost connection, not settling) stops the capture
at once; the arm is told to stop, every complete frame stays on disk and ``--resume`` continues
after it. Any other interruption (camera fault, Ctrl-C, a full disk) also stops the arm before the
error propagates; a frame that cannot be written (a full disk) becomes a CaptureError that says
the frames already on disk are valid and resumable. The exception carries the summary so far as
``exc.summary``.
"""

from __future__ import annotations

import errno
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from .capture import CaptureWriter
from .errors import ArmFaultError, CaptureError, FrameTimeoutError, HardwareError, JointLimitError
from .interfaces import Arm, Camera
from .progress import progress


class TrajectoryOptions(BaseModel):
    """Step-and-shoot wrist rotation, optionally repeated at several tilts of another joint."""

    model_config = ConfigDict(extra="forbid")

    wrist_start_deg: float = Field(-150.0, description="First wrist angle, degrees, relative to the start pose.")
    wrist_stop_deg: float = Field(150.0, description="Last wrist angle, degrees, relative to the start pose (inclusive).")
    steps: int = Field(24, ge=1, description="Wrist angles per tilt, evenly spaced from start to stop.")
    tilt_joint: int | None = Field(4, description="Joint tilted for extra coverage (UR wrist 2 = 4); null = none.")
    tilt_deg: list[float] = Field([0.0, 25.0], description="Tilt offsets, degrees, relative to the start pose; one wrist sweep each.")
    relative: bool = Field(True, description="Angles are offsets from the arm's joints at start (else absolute).")


class CaptureLoopOptions(BaseModel):
    """How each pose is visited and which frame is kept."""

    model_config = ConfigDict(extra="forbid")

    speed: float = Field(0.3, gt=0, le=3.14, description="Joint speed cap, rad/s, passed to the arm for every move.")
    acceleration: float = Field(0.5, gt=0, le=10.0, description="Joint acceleration cap, rad/s^2.")
    settle_s: float = Field(0.2, ge=0, description="The arm must stay still this long (s) before frames are grabbed.")
    steady_tol_rad: float = Field(1e-3, gt=0, description="Largest joint change between polls (rad) that counts as still.")
    steady_timeout_s: float = Field(10.0, gt=0, description="Give up waiting for the arm to settle after this long (s).")
    poll_s: float = Field(0.02, ge=0, description="Interval between arm polls while settling (s).")
    frames_per_pose: int = Field(3, ge=1, description="Frames grabbed after settling; the one nearest the pose time is kept.")
    frame_timeout_s: float = Field(2.0, gt=0, description="Timeout for one camera read (s).")
    retries: int = Field(2, ge=0, description="Extra grab attempts at a pose when the camera times out; then the pose is dropped.")


@dataclass
class CaptureSummary:
    out: Path
    frames_total: int
    frames_new: int
    targets: int
    dropped: list[dict[str, Any]] = field(default_factory=list)
    wrist_deg: list[float] = field(default_factory=list)
    stopped: str | None = None

    def lines(self) -> list[str]:
        cov = (f"wrist {min(self.wrist_deg):.0f}..{max(self.wrist_deg):.0f} deg, "
               f"{len(set(np.round(self.wrist_deg, 1)))} distinct angles") if self.wrist_deg else "no frames"
        out = [f"capture: {self.frames_total} frames in {self.out} ({self.frames_new} new, {self.targets} poses planned)",
               f"coverage: {cov}", f"dropped: {len(self.dropped)}"]
        out += [f"  pose {d['target']}: {d['reason']}" for d in self.dropped]
        if self.stopped:
            out.append(f"stopped early: {self.stopped}")
        return out

    def to_json(self) -> dict[str, Any]:
        return {"out": str(self.out), "frames_total": self.frames_total, "frames_new": self.frames_new,
                "targets": self.targets, "dropped": self.dropped, "wrist_deg": self.wrist_deg, "stopped": self.stopped}


def plan_targets(q0: np.ndarray, traj: TrajectoryOptions, wrist_joint: int) -> list[np.ndarray]:
    """Joint targets (radians) for the trajectory, starting from joints ``q0``."""
    q0 = np.asarray(q0, dtype=np.float64)
    wrist = np.radians(np.linspace(traj.wrist_start_deg, traj.wrist_stop_deg, traj.steps))
    tilts = np.radians(traj.tilt_deg) if traj.tilt_joint is not None else np.zeros(1)
    targets = []
    for k, tilt in enumerate(tilts):
        # Alternate the sweep direction so the wrist never unwinds between tilts.
        sweep = wrist if k % 2 == 0 else wrist[::-1]
        for a in sweep:
            q = q0.copy() if traj.relative else np.zeros_like(q0)
            if not traj.relative:
                q[:] = q0
                q[wrist_joint] = 0.0
                if traj.tilt_joint is not None:
                    q[traj.tilt_joint] = 0.0
            q[wrist_joint] += a
            if traj.tilt_joint is not None:
                q[traj.tilt_joint] += tilt
            targets.append(q)
    return targets


def _wait_steady(arm: Arm, opts: CaptureLoopOptions) -> tuple[Any, float]:
    """Poll until joints stay within tolerance for settle_s; returns (state, host time)."""
    t_start = time.monotonic()
    prev = arm.state()
    still_since = time.monotonic()
    while True:
        if opts.poll_s:
            time.sleep(opts.poll_s)
        cur = arm.state()
        now = time.monotonic()
        if np.abs(cur.joints - prev.joints).max() > opts.steady_tol_rad:
            still_since = now
        prev = cur
        if now - still_since >= opts.settle_s:
            return cur, now
        if now - t_start > opts.steady_timeout_s:
            raise ArmFaultError(f"the arm did not settle within {opts.steady_timeout_s:.1f} s "
                                "(still moving, or joint readings are noisy: raise steady_tol_rad)")


#: Most stale frames (arrived before the pose time) skipped per grab before giving up on freshness.
MAX_STALE_FRAMES = 60


def _arrival(frame: Any) -> float:
    """Host arrival time of a frame: the camera's ``meta["t_host"]`` if given, else now."""
    t = (getattr(frame, "meta", None) or {}).get("t_host")
    return float(t) if t is not None else time.monotonic()


def _grab(camera: Camera, t_pose: float, opts: CaptureLoopOptions) -> tuple[Any, float]:
    """Grab frames_per_pose fresh frames after t_pose; keep the one that arrived nearest t_pose.

    Frames that arrived before t_pose (buffered during the motion) are skipped. A timeout after at
    least one fresh frame keeps the best frame so far; with none it propagates. Returns
    (frame, host arrival time).
    """
    best, best_t, best_dt = None, 0.0, float("inf")
    fresh = stale = 0
    while fresh < opts.frames_per_pose:
        try:
            frame = camera.read(opts.frame_timeout_s)
        except FrameTimeoutError:
            if best is None:
                raise
            break
        t = _arrival(frame)
        if t < t_pose and stale < MAX_STALE_FRAMES:
            stale += 1
            continue
        fresh += 1
        dt = abs(t - t_pose)
        if dt < best_dt:
            best, best_t, best_dt = frame, t, dt
    return best, best_t


def _safe_stop(arm: Arm) -> None:
    """Stop the arm; a second fault while stopping (lost connection) must not hide the first."""
    try:
        arm.stop()
    except Exception:  # noqa: BLE001 - the original error is what the user needs to see
        pass


def _resume_state(out: Path) -> tuple[list[dict[str, Any]], list[float] | None]:
    """(committed sidecar records, start joints) of a capture being resumed (([], None) if none)."""
    from .capture import committed_frames

    _, records, meta = committed_frames(out)
    q0 = meta.get("start_joints")
    if q0 is None and records:  # captures written before the sidecar recorded start_joints
        q0 = records[0].get("q0")
    return records, q0


def _write_failed(out: Path, n_frames: int, k: int, n_targets: int, exc: OSError) -> CaptureError:
    """The error for a frame that could not be written (disk full, read-only, I/O error)."""
    why = exc.strerror or str(exc)
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        why += ": the disk is full"
    return CaptureError(f"capture stopped at pose {k}/{n_targets}: writing into {out} failed ({why}). The {n_frames} "
                        f"frames already in {out} are complete and valid; free space and re-run with --resume")


def run_capture(camera: Camera, arm: Arm, out: str | Path, T_W_C: np.ndarray, *,
                trajectory: TrajectoryOptions, loop: CaptureLoopOptions, resume: bool = False,
                sources: dict[str, Any] | None = None,
                show_progress: bool = True, extra_targets: list[np.ndarray] | None = None) -> CaptureSummary:
    """Run the capture loop with connected devices and write the capture folder ``out``.

    Every target is checked against the arm's limits before the first motion. A camera timeout is
    retried ``loop.retries`` times, then the pose is dropped (and reported); ``--resume`` retries
    dropped poses. An arm fault stops the capture at once: the arm is told to stop, every complete
    frame stays on disk, and an ArmFaultError says how to resume. Any other error also stops the
    arm first. Errors carry the summary so far as ``exc.summary``. Returns the summary.
    extra_targets: absolute joint targets (radians) visited after the trajectory's (the views of
    ``gautoao capture --resume --views FILE``, e.g. from ``gautoao suggest-views``).
    The camera's ``ground_truth()`` (a simulation's) is written as the capture's ``labels.json``.
    """
    camera.require_connected()
    arm.require_connected()
    out = Path(out)
    start = arm.state()
    q0 = np.asarray(start.joints, dtype=np.float64)
    previous, q_start = _resume_state(out) if resume else ([], None)
    if q_start is not None:  # plan from the original start pose, not where the arm is now
        q0 = np.asarray(q_start, dtype=np.float64)
    targets = plan_targets(q0, trajectory, arm.wrist_joint) + [np.asarray(q, np.float64) for q in extra_targets or []]
    for k, q in enumerate(targets):  # all targets checked before anything moves
        try:
            arm.check_target(q)
        except JointLimitError as exc:
            raise JointLimitError(f"trajectory pose {k} is not reachable: {exc}. Narrow the trajectory "
                                  "(wrist_start_deg / wrist_stop_deg / tilt_deg)") from None
    for rec in previous:  # a resumed capture must follow the plan it was started with
        t_idx, q_rec = rec.get("target"), rec.get("q_target")
        if t_idx is None or q_rec is None:
            continue
        if int(t_idx) >= len(targets) or np.abs(np.asarray(q_rec) - targets[int(t_idx)]).max() > 1e-6:
            raise CaptureError(f"{out}: cannot resume, the trajectory differs from the one this capture was "
                               f"started with (pose {t_idx}); use the same capture.trajectory or a new folder")
    fresh_folder = not previous and q_start is None  # a started capture keeps its start joints
    try:
        writer = CaptureWriter(out, camera.intrinsics(), T_W_C, depth_scale=camera.depth_scale(),
                               camera_serial=camera.serial(), sources=sources, ground_truth=camera.ground_truth(),
                               start_joints=q0, resume=resume)
    except OSError as exc:
        raise _write_failed(out, len(previous), 0, len(targets), exc) from exc
    done = writer.completed_targets()
    summary = CaptureSummary(out, writer.n_frames, 0, len(targets),
                             wrist_deg=[float(f.get("wrist_deg", 0.0)) for f in writer.frame_records()])
    todo = [k for k in range(len(targets)) if k not in done]
    bar = progress(todo, desc="capture", unit="pose", disable=not show_progress)
    k = -1
    try:
        for k in bar:
            q = targets[k]
            try:
                arm.move_joints(q, loop.speed, loop.acceleration)
                state, t_pose = _wait_steady(arm, loop)
            except ArmFaultError as exc:
                _safe_stop(arm)
                summary.stopped = f"arm fault at pose {k}: {exc}"
                raise ArmFaultError(f"capture stopped at pose {k}/{len(targets)}: {exc}. {writer.n_frames} complete "
                                    f"frames are kept in {out}; fix the arm and re-run with --resume") from exc
            frame, t_frame, last = None, 0.0, ""
            for _attempt in range(loop.retries + 1):
                try:
                    frame, t_frame = _grab(camera, t_pose, loop)
                    break
                except FrameTimeoutError as exc:
                    last = str(exc)
            if frame is None:
                summary.dropped.append({"target": k, "reason": f"camera timed out {loop.retries + 1} times ({last})"})
                continue
            wrist_deg = float(np.degrees(q[arm.wrist_joint] - q0[arm.wrist_joint]))
            try:
                writer.write_frame(frame, state, extra={"target": k, "wrist_deg": wrist_deg, "q0": q0.tolist(),
                                                        "q_target": q.tolist(), "t_host_pose": t_pose,
                                                        "t_host_frame": t_frame})
            except OSError as exc:
                raise _write_failed(out, writer.n_frames, k, len(targets), exc) from exc
            summary.frames_new += 1
            summary.wrist_deg.append(wrist_deg)
            if hasattr(bar, "set_postfix"):
                bar.set_postfix(frames=writer.n_frames, dropped=len(summary.dropped))
    except HardwareError as exc:
        summary.frames_total = writer.n_frames
        if summary.stopped is None:
            _safe_stop(arm)
            summary.stopped = f"hardware fault at pose {k}: {exc}"
            new = _rewrap(exc, f"capture stopped at pose {k}/{len(targets)}: {exc}. {writer.n_frames} complete "
                               f"frames are kept in {out}; fix the cause and re-run with --resume")
            new.summary = summary  # type: ignore[attr-defined]
            raise new from exc
        exc.summary = summary  # type: ignore[attr-defined]
        raise
    except BaseException as exc:  # Ctrl-C, disk full, a bug: never leave the arm moving
        _safe_stop(arm)
        summary.frames_total = writer.n_frames
        summary.stopped = f"interrupted at pose {k}: {type(exc).__name__}: {exc}"
        exc.summary = summary  # type: ignore[attr-defined]
        raise
    finally:
        summary.frames_total = writer.n_frames
        if writer.n_frames == 0 and fresh_folder:
            _remove_empty(out)
    if writer.n_frames == 0:
        raise CaptureError(f"no frame could be captured into {out}: {summary.dropped[:1]}")
    return summary


def _rewrap(exc: HardwareError, message: str) -> HardwareError:
    """The same error type with a new message (falls back to HardwareError for odd constructors)."""
    try:
        return type(exc)(message)
    except TypeError:
        return HardwareError(message)


def _remove_empty(out: Path) -> None:
    """Remove the JSON files of a capture that got no frame, so a plain re-run can start again."""
    from .capture import SIDECAR, TRANSFORMS

    for name in (SIDECAR, TRANSFORMS):
        (out / name).unlink(missing_ok=True)
