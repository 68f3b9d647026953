"""The ur_rtde arm: receive side against a fake RTDE server driven by the real ur_rtde client,
control side against a test double at the RTDEControlInterface (no robot needed)."""

from __future__ import annotations

import time

import numpy as np
import pytest
from gautoao_plugins.ur_rtde import UrRtdeOptions
from gautoao_plugins.ur_rtde.arm import UrRtdeArm
from gautoao_plugins.ur_rtde.kinematics import flange_pose
from log_capture import log_lines

from gautoao_core.acquisition import CaptureLoopOptions, TrajectoryOptions, run_capture
from gautoao_core.capture import read_capture
from gautoao_core.errors import ArmFaultError, HardwareError, JointLimitError
from gautoao_core.geometry import T_to_ur_pose, ur_pose_to_T

pytest.importorskip("rtde_receive")

Q0 = np.array([0.0, -1.2, 1.4, -1.8, -1.5708, 0.0])
TCP = np.eye(4)
TCP[2, 3] = 0.1
PROTECTIVE_STOP_BITS = 1 << 2  # safety_status_bits: IS_PROTECTIVE_STOPPED
EMERGENCY_STOP_BITS = 1 << 7  # IS_EMERGENCY_STOPPED


def _put(server, q) -> None:
    server.send("q " + " ".join(repr(float(v)) for v in q))
    server.send("pose " + " ".join(repr(float(v)) for v in T_to_ur_pose(flange_pose("ur3", q) @ TCP)))


class ControlDouble:
    """Stands in for RTDEControlInterface: moveJ moves the fake controller's joints and pose."""

    def __init__(self, server, arm_ref, *, stop_at_move: int | None = None) -> None:
        self.server, self.arm_ref, self.stop_at_move = server, arm_ref, stop_at_move
        self.calls: list[tuple[list[float], float, float, bool]] = []
        self.stopj = 0
        self.connected = True

    def moveJ(self, q, speed, acceleration, asynchronous):  # noqa: N802 - ur_rtde's name
        self.calls.append((list(q), speed, acceleration, asynchronous))
        if self.stop_at_move is not None and len(self.calls) - 1 == self.stop_at_move:
            self.server.send(f"safety_status_bits {PROTECTIVE_STOP_BITS}")
            self.server.send("safety_mode 3")
            time.sleep(0.05)
            return False
        _put(self.server, q)
        recv = self.arm_ref[0]._recv
        deadline = time.monotonic() + 2
        while np.abs(np.asarray(recv.getActualQ()) - q).max() > 1e-9:  # blocks until "done"
            assert time.monotonic() < deadline, "fake controller did not take the new joints"
            time.sleep(0.002)
        return True

    def stopJ(self, deceleration):  # noqa: N802
        self.stopj += 1

    def isConnected(self):  # noqa: N802
        return self.connected

    def stopScript(self):  # noqa: N802
        pass

    def disconnect(self):
        self.connected = False


def _arm(server, *, stop_at_move=None, **opts):
    ref: list = []
    made: list[ControlDouble] = []

    def control(host, freq):
        made.append(ControlDouble(server, ref, stop_at_move=stop_at_move))
        return made[0]

    o = UrRtdeOptions(host=server.host, model="ur3", **opts)
    arm = UrRtdeArm(o, control_factory=control)
    ref.append(arm)
    return arm, made


def test_receive_side_reports_pose_and_joints(fake_rtde):
    q = Q0 + 0.1
    _put(fake_rtde, q)
    arm, _ = _arm(fake_rtde)
    with arm:
        s = arm.state()
        np.testing.assert_allclose(s.joints, q, atol=1e-12)
        np.testing.assert_allclose(s.T_W_E, ur_pose_to_T(T_to_ur_pose(flange_pose("ur3", q) @ TCP)), atol=1e-12)
        t1 = s.timestamp
        time.sleep(0.05)
        assert arm.state().timestamp > t1  # the controller clock advances


@pytest.mark.parametrize("bits, mode, match", [(PROTECTIVE_STOP_BITS, 3, "protective stop"),
                                               (EMERGENCY_STOP_BITS, 7, "emergency-stopped"),
                                               (1, 5, "SAFEGUARD_STOP")])
def test_safety_stops_raise_arm_fault(fake_rtde, bits, mode, match):
    _put(fake_rtde, Q0)
    arm, made = _arm(fake_rtde)
    with arm:
        arm.state()
        fake_rtde.send(f"safety_status_bits {bits}")
        fake_rtde.send(f"safety_mode {mode}")
        time.sleep(0.05)
        with pytest.raises(ArmFaultError, match=match):
            arm.state()
        with pytest.raises(ArmFaultError, match=match):
            arm.move_wrist(0.3)
        assert made[0].calls == []


def test_lost_and_hung_connections_raise_arm_fault(fake_rtde):
    _put(fake_rtde, Q0)
    arm, _ = _arm(fake_rtde, stale_s=0.2)
    with arm:
        arm.state()
        fake_rtde.send("freeze")
        arm.state()  # starts the staleness clock
        time.sleep(0.35)
        with pytest.raises(ArmFaultError, match="no new RTDE state"):
            arm.state()
    arm2, _ = _arm(fake_rtde)
    fake_rtde.close()  # the next connection attempt finds nobody
    with pytest.raises(HardwareError, match="cannot reach the robot"):
        arm2.connect()


def test_dropped_connection_raises_arm_fault(fake_rtde):
    _put(fake_rtde, Q0)
    arm, _ = _arm(fake_rtde)
    with arm:
        arm.state()
        fake_rtde.send("drop")
        time.sleep(0.3)
        with pytest.raises(ArmFaultError, match="lost the RTDE connection"):
            arm.state()


def test_moves_are_capped_and_checked_before_motion(fake_rtde):
    _put(fake_rtde, Q0)
    arm, made = _arm(fake_rtde, max_speed=0.4, max_acceleration=0.8,
                        joint_lower_deg=[-360, -360, -360, -360, -360, -90], joint_upper_deg=[360] * 5 + [90])
    with arm:
        ctrl = made[0]
        arm.move_wrist(0.5, speed=3.0, acceleration=5.0)
        q, speed, acc, asynchronous = ctrl.calls[-1]
        assert (speed, acc, asynchronous) == (0.4, 0.8, False)
        np.testing.assert_allclose(arm.state().joints[5], 0.5, atol=1e-12)
        with pytest.raises(JointLimitError, match="joint 5 target 120.0 deg"):
            arm.move_wrist(np.radians(120))
        bad = Q0.copy()
        bad[1] += 1.2  # shoulder swing: the TCP would leave the box
        with pytest.raises(JointLimitError, match="outside the workspace box"):
            arm.move_joints(bad)
        far = Q0.copy()
        far[0] += np.radians(200)  # the base would turn 200 deg in one move
        with pytest.raises(JointLimitError, match="joint 0 would move 200.0 deg.*max_step_deg"):
            arm.move_joints(far)
        assert len(ctrl.calls) == 1  # nothing else was sent


def test_wrist_move_refused_when_tcp_outside_box(fake_rtde):
    _put(fake_rtde, Q0)
    arm, made = _arm(fake_rtde, workspace_min=[-0.5, -0.5, 0.5], workspace_max=[0.5, 0.5, 0.9])
    with arm:
        x, y, z = (flange_pose("ur3", Q0) @ TCP)[:3, 3]  # a wrist turn keeps the TCP where it is
        with pytest.raises(JointLimitError, match=rf"TCP \[{x:.3f}, {y:.3f}, {z:.3f}\] m is outside the workspace box"):
            arm.move_wrist(0.2)
        assert made[0].calls == []


def test_dry_run_prints_and_never_opens_control(fake_rtde):
    _put(fake_rtde, Q0)
    arm, made = _arm(fake_rtde, dry_run=True)
    with arm, log_lines() as logs:
        arm.move_wrist(0.3)
        arm.move_wrist(-0.3)
        np.testing.assert_allclose(arm.state().joints, Q0, atol=1e-12)  # nothing moved
    assert made == []
    assert len(logs) == 2 and logs[0].startswith("dry run: moveJ") and "17.2] deg" in logs[0]
    assert "-> " in logs[1] and logs[1].split("->")[0].strip().endswith("17.2] deg")


def test_capture_through_rtde_and_protective_stop(fake_rtde, tmp_path):
    import hw_plugins

    _put(fake_rtde, Q0)
    traj = TrajectoryOptions(wrist_start_deg=-30, wrist_stop_deg=30, steps=3, tilt_joint=None)
    loop = CaptureLoopOptions(settle_s=0.02, poll_s=0.005, frames_per_pose=1, retries=0)
    cam = hw_plugins.FlakyCamera(hw_plugins.FlakyCameraOptions())
    arm, made = _arm(fake_rtde)
    with cam, arm:
        s = run_capture(cam, arm, tmp_path / "ok", cam.T_W_C(), trajectory=traj, loop=loop, show_progress=False)
    assert s.frames_total == 3
    cap = read_capture(tmp_path / "ok")
    for f in cap.frames:  # T_W_E is what RTDE reported at the commanded joints
        np.testing.assert_allclose(f.T_W_E, flange_pose("ur3", f.joints) @ TCP, atol=1e-9)
    np.testing.assert_allclose(np.degrees([f.joints[5] for f in cap.frames]), [-30, 0, 30], atol=1e-9)

    _put(fake_rtde, Q0)
    arm, made = _arm(fake_rtde, stop_at_move=1)
    with cam, arm:
        with pytest.raises(ArmFaultError, match="protective stop.*1 complete frames.*--resume"):
            run_capture(cam, arm, tmp_path / "stop", cam.T_W_C(), trajectory=traj, loop=loop, show_progress=False)
        assert made[0].stopj >= 1 and len(made[0].calls) == 2
    assert len(read_capture(tmp_path / "stop")) == 1
