import numpy as np
import pytest

from gautoao_core.acquisition import CaptureLoopOptions, TrajectoryOptions, plan_targets, run_capture
from gautoao_core.capture import read_capture
from gautoao_core.errors import JointLimitError

FAST = CaptureLoopOptions(settle_s=0, poll_s=0, frames_per_pose=2, retries=1)


def test_plan_targets_covers_range_and_alternates():
    t = plan_targets(np.zeros(6), TrajectoryOptions(wrist_start_deg=-90, wrist_stop_deg=90, steps=3,
                                                    tilt_joint=4, tilt_deg=[0, 20]), wrist_joint=5)
    assert len(t) == 6
    assert np.allclose(np.degrees([q[5] for q in t]), [-90, 0, 90, 90, 0, -90])
    assert np.allclose(np.degrees([q[4] for q in t]), [0, 0, 0, 20, 20, 20])


def test_capture_with_mocks_and_resume(mock_registry, tmp_path):
    cam = mock_registry.create("camera", "mock")
    arm = mock_registry.create("arm", "mock")
    traj = TrajectoryOptions(steps=4, tilt_joint=None)
    with cam, arm:
        s = run_capture(cam, arm, tmp_path / "c", cam.T_W_C(), trajectory=traj, loop=FAST, show_progress=False)
    assert s.frames_total == 4 and s.dropped == []
    cap = read_capture(tmp_path / "c")
    assert [f.extra["target"] for f in cap.frames] == [0, 1, 2, 3]
    with cam, arm:  # resuming a complete capture adds nothing
        s2 = run_capture(cam, arm, tmp_path / "c", cam.T_W_C(), trajectory=traj, loop=FAST, resume=True,
                         show_progress=False)
    assert s2.frames_new == 0 and s2.frames_total == 4


def test_unreachable_trajectory_refused_before_motion(mock_registry, tmp_path):
    cam = mock_registry.create("camera", "mock")
    arm = mock_registry.create("arm", "mock", {"limit_deg": 90})
    with cam, arm:
        with pytest.raises(JointLimitError, match="trajectory pose 0"):
            run_capture(cam, arm, tmp_path / "c", cam.T_W_C(), trajectory=TrajectoryOptions(tilt_joint=None),
                        loop=FAST, show_progress=False)
        assert arm.moves == 0


def test_camera_timeouts_drop_poses_with_reason(mock_registry, tmp_path):
    cam = mock_registry.create("camera", "mock", {"fail_after": 4})
    arm = mock_registry.create("arm", "mock")
    with cam, arm:
        s = run_capture(cam, arm, tmp_path / "c", cam.T_W_C(), trajectory=TrajectoryOptions(steps=3, tilt_joint=None),
                        loop=FAST, show_progress=False)
    assert s.frames_total == 2 and [d["target"] for d in s.dropped] == [2]
    assert "timed out 2 times" in s.dropped[0]["reason"]
    assert "dropped: 1" in "\n".join(s.lines())
