"""The UR arm over RTDE (rtde_receive / rtde_control are imported when it connects)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from gautoao_core.errors import ArmFaultError, HardwareError, JointLimitError, MissingDependencyError
from gautoao_core.geometry import ur_pose_to_T
from gautoao_core.interfaces import Arm
from gautoao_core.logs import get_logger
from gautoao_core.types import ArmState

from .kinematics import tcp_offset, tcp_path

log = get_logger(__name__)  # gautoao.plugins.ur_rtde.arm: lines tagged [ur_rtde]

#: RTDE safety_mode values (UR Client Interface / RTDE guide) that allow motion.
MOTION_OK_SAFETY_MODES = {1: "NORMAL", 2: "REDUCED"}
SAFETY_MODE_NAMES = {
    1: "NORMAL", 2: "REDUCED", 3: "PROTECTIVE_STOP", 4: "RECOVERY", 5: "SAFEGUARD_STOP",
    6: "SYSTEM_EMERGENCY_STOP", 7: "ROBOT_EMERGENCY_STOP", 8: "VIOLATION", 9: "FAULT",
    10: "VALIDATE_JOINT_ID", 11: "UNDEFINED_SAFETY_MODE", 12: "AUTOMATIC_MODE_SAFEGUARD_STOP",
    13: "SYSTEM_THREE_POSITION_ENABLING_STOP",
}
#: Outputs the receive interface subscribes to (a small recipe keeps the RTDE load low).
RECEIVE_VARIABLES = ["timestamp", "actual_q", "actual_TCP_pose", "robot_mode", "safety_mode",
                     "safety_status_bits", "runtime_state"]


def _default_receive(host: str, frequency: float) -> Any:
    try:
        import rtde_receive
    except ImportError:
        raise MissingDependencyError("ur-rtde", "ur", "the ur_rtde arm") from None
    return rtde_receive.RTDEReceiveInterface(host, frequency, RECEIVE_VARIABLES)


def _default_control(host: str, frequency: float) -> Any:
    try:
        import rtde_control
    except ImportError:
        raise MissingDependencyError("ur-rtde", "ur", "the ur_rtde arm") from None
    return rtde_control.RTDEControlInterface(host, frequency)


def _deg(q: np.ndarray) -> str:
    return "[" + ", ".join(f"{v:.1f}" for v in np.degrees(q)) + "] deg"


class UrRtdeArm(Arm):
    """UR arm: state from RTDE receive, guarded moveJ through RTDE control.

    ``receive_factory(host, frequency)`` / ``control_factory(host, frequency)`` build the two ur_rtde
    interfaces; tests pass doubles. With ``dry_run`` the control interface is never built.
    """

    def __init__(self, o: Any, *, receive_factory: Callable[[str, float], Any] | None = None,
                 control_factory: Callable[[str, float], Any] | None = None) -> None:
        self.o = o
        self._receive_factory = receive_factory or _default_receive
        self._control_factory = control_factory or _default_control
        self._recv: Any = None
        self._ctrl: Any = None
        self._last_ts: float | None = None
        self._last_change = 0.0
        #: Motions sent (or, in dry run, printed): (q_from, q_to, speed, acceleration).
        self.planned: list[tuple[np.ndarray, np.ndarray, float, float]] = []
        self._dry_q: np.ndarray | None = None  # dry run: where the arm would be after the printed moves

    # ------------------------------------------------------------------ lifecycle
    def _connect(self) -> None:
        o = self.o
        try:
            self._recv = self._receive_factory(o.host, o.frequency)
        except RuntimeError as exc:
            raise HardwareError(f"ur_rtde: cannot reach the robot at {o.host}:30004 ({exc}); check the network "
                                "cable, the IP address (pendant: Settings > System > Network) and that the "
                                "controller is on") from None
        try:
            deadline = time.monotonic() + o.connect_timeout_s
            while self._recv.getTimestamp() <= 0.0:  # no state packet yet
                if time.monotonic() > deadline:
                    raise HardwareError(f"ur_rtde: connected to {o.host} but received no robot state within "
                                        f"{o.connect_timeout_s:.1f} s")
                time.sleep(0.01)
            self._last_ts, self._last_change = None, time.monotonic()
            self._health("connecting")
            if not o.dry_run:
                try:
                    self._ctrl = self._control_factory(o.host, o.frequency)
                except RuntimeError as exc:
                    raise HardwareError(f"ur_rtde: cannot open the control interface on {o.host} ({exc}); on "
                                        "e-Series robots switch the pendant to Remote Control, and stop any "
                                        "running program") from None
        except BaseException:
            self._close()
            raise

    def _close(self) -> None:
        for iface, calls in ((self._ctrl, ("stopScript", "disconnect")), (self._recv, ("disconnect",))):
            if iface is None:
                continue
            for name in calls:
                try:
                    getattr(iface, name)()
                except Exception:  # noqa: BLE001 - best effort while closing a possibly dead link
                    pass
        self._ctrl = self._recv = None

    def _disconnect(self) -> None:
        self._close()

    # ------------------------------------------------------------------ state and health
    def _health(self, when: str) -> None:
        """Raise ArmFaultError when the robot cannot (or must not) move."""
        r, host = self._recv, self.o.host
        if r is None or not r.isConnected():
            raise ArmFaultError(f"lost the RTDE connection to the robot at {host} ({when}); check the network "
                                "cable and the controller, then re-run")
        if r.isEmergencyStopped():
            raise ArmFaultError(f"the robot is emergency-stopped ({when}); make the area safe, release the "
                                "e-stop button and re-enable the arm on the pendant before resuming")
        if r.isProtectiveStopped():
            raise ArmFaultError(f"the robot is in a protective stop ({when}), usually a collision or a force "
                                "limit; clear the cause and unlock the protective stop on the pendant")
        mode = int(r.getSafetyMode())
        if mode not in MOTION_OK_SAFETY_MODES:
            raise ArmFaultError(f"the robot's safety mode is {SAFETY_MODE_NAMES.get(mode, mode)} ({when}); "
                                "resolve it on the pendant before resuming")
        ts = float(r.getTimestamp())
        now = time.monotonic()
        if ts != self._last_ts:
            self._last_ts, self._last_change = ts, now
        elif now - self._last_change > self.o.stale_s:
            raise ArmFaultError(f"no new RTDE state from {host} for {now - self._last_change:.1f} s ({when}); "
                                "the connection is lost")
        if self._ctrl is not None and not self._ctrl.isConnected():
            raise ArmFaultError(f"lost the RTDE control connection to {host} ({when}); the control script "
                                "stopped (pendant program, remote control mode, or network)")

    def state(self) -> ArmState:
        self.require_connected()
        self._health("reading the state")
        r = self._recv
        q = np.asarray(r.getActualQ(), dtype=np.float64)
        pose = np.asarray(r.getActualTCPPose(), dtype=np.float64)
        if q.shape != (6,) or pose.shape != (6,):
            raise ArmFaultError(f"ur_rtde: malformed state from {self.o.host} (q {q.shape}, pose {pose.shape})")
        return ArmState(T_W_E=ur_pose_to_T(pose), joints=q, timestamp=float(r.getTimestamp()))

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        return np.radians(self.o.joint_lower_deg), np.radians(self.o.joint_upper_deg)

    # ------------------------------------------------------------------ checks
    def _box_violation(self, points: np.ndarray) -> str | None:
        lo, hi = np.asarray(self.o.workspace_min), np.asarray(self.o.workspace_max)
        bad = np.flatnonzero(np.any((points < lo) | (points > hi), axis=1))
        if bad.size == 0:
            return None
        p = points[bad[0]]
        return (f"TCP [{p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}] m is outside the workspace box "
                f"{list(self.o.workspace_min)}..{list(self.o.workspace_max)} m")

    def check_target(self, q: np.ndarray) -> None:
        """Joint limits, then the predicted TCP at ``q`` against the workspace box (nothing moves)."""
        super().check_target(q)
        if self._recv is None:
            return  # planning before connect: limits only; the box is checked again before each move
        now = self.state()
        offset = tcp_offset(self.o.model, now.joints, now.T_W_E)
        msg = self._box_violation(tcp_path(self.o.model, q, q, offset, 2)[:1])
        if msg:
            raise JointLimitError(f"target {_deg(np.asarray(q))}: predicted {msg}; nothing was moved")

    def _check_move(self, now: ArmState, start: np.ndarray, q: np.ndarray) -> None:
        step = np.abs(q - start)
        j = int(np.argmax(step))
        if np.degrees(step[j]) > self.o.max_step_deg:
            raise JointLimitError(f"joint {j} would move {np.degrees(step[j]):.1f} deg in one motion, more than "
                                  f"max_step_deg {self.o.max_step_deg:.0f}; nothing was moved")
        msg = self._box_violation(now.T_W_E[None, :3, 3])
        if msg:
            raise JointLimitError(f"the current {msg}; move the arm into the box with the pendant first, "
                                  "nothing was moved")
        offset = tcp_offset(self.o.model, now.joints, now.T_W_E)
        msg = self._box_violation(tcp_path(self.o.model, start, q, offset, self.o.path_samples))
        if msg:
            raise JointLimitError(f"move to {_deg(q)}: on the way the predicted {msg}; nothing was moved")

    # ------------------------------------------------------------------ motion
    def _move_joints(self, q: np.ndarray, speed: float, acceleration: float) -> None:
        speed = min(float(speed), self.o.max_speed)
        acceleration = min(float(acceleration), self.o.max_acceleration)
        now = self.state()
        start = self._dry_q if (self.o.dry_run and self._dry_q is not None) else now.joints
        self._check_move(now, start, q)
        self.planned.append((start.copy(), q.copy(), speed, acceleration))
        if self.o.dry_run:
            self._dry_q = q.copy()
            log.info(f"dry run: moveJ {_deg(start)} -> {_deg(q)} at {speed:.2f} rad/s, "
                     f"{acceleration:.2f} rad/s^2 (not moving)")
            return
        if self._ctrl is None:
            raise ArmFaultError("ur_rtde: the control interface is not open")
        try:
            ok = self._ctrl.moveJ(q.tolist(), speed, acceleration, False)
        except RuntimeError as exc:
            self._health("during moveJ")
            raise ArmFaultError(f"moveJ failed: {exc}") from None
        self._health("after moveJ")  # a stop during the motion ends moveJ early
        if not ok:
            raise ArmFaultError(f"moveJ to {_deg(q)} did not complete (the controller refused or aborted it)")

    def stop(self) -> None:
        """Decelerate any motion to a stop; safe when idle, in dry run and after a lost connection."""
        if self._ctrl is None:
            return
        try:
            self._ctrl.stopJ(2.0)
        except Exception:  # noqa: BLE001 - the link may already be gone; the robot then stops itself
            pass
