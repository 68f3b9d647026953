"""`gautoao capture` end to end with fault injection, resume and replay (no hardware)."""

from __future__ import annotations

import json
from pathlib import Path

import hw_plugins
import numpy as np
import pytest
import yaml
from log_capture import log_lines

from gautoao_core.acquisition import CaptureLoopOptions, TrajectoryOptions, run_capture
from gautoao_core.capture import read_capture
from gautoao_core.cli import main
from gautoao_core.errors import ArmFaultError, HardwareError
from gautoao_core.registry import load_registry

N_POSES = 10  # 5 wrist angles x 2 tilts


@pytest.fixture(autouse=True)
def _registry(monkeypatch):
    """The installed plugins plus the fault-injection test plugins, for the CLI."""

    def reg():
        r = load_registry()
        r.register_plugin(hw_plugins, distribution="gautoao-tests")
        return r

    monkeypatch.setattr("gautoao_core.commands.capture.registry", reg)
    return reg


def _config(tmp_path: Path, camera: dict | None = None, arm: dict | None = None) -> Path:
    cfg = {"name": "hw", "stages": ["capture"],
           "capture": {"camera": camera or {"plugin": "flaky"}, "arm": arm or {"plugin": "toy"},
                       "trajectory": {"wrist_start_deg": -60, "wrist_stop_deg": 60, "steps": 5, "tilt_deg": [0, 15]},
                       "loop": {"settle_s": 0, "poll_s": 0, "frames_per_pose": 2, "retries": 0}}}
    path = tmp_path / f"cfg{len(list(tmp_path.glob('cfg*.yaml')))}.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def _poses(cap) -> dict[int, np.ndarray]:
    return {int(f.extra["target"]): f.T_W_E for f in cap.frames}


def test_uninterrupted_capture_writes_summary(tmp_path, capsys):
    out = tmp_path / "cap"
    assert main(["capture", str(_config(tmp_path)), "--out", str(out)]) == 0
    cap = read_capture(out)
    assert len(cap) == N_POSES
    summary = json.loads((out / "capture_summary.json").read_text())
    assert summary["frames_total"] == N_POSES and summary["dropped"] == [] and summary["stopped"] is None
    assert "[capture] coverage: wrist -60..60 deg, 5 distinct angles" in capsys.readouterr().err
    # Both clocks are kept; the kept frame arrived after the arm was steady (host clock).
    for f in cap.frames:
        assert f.t_cam is not None and f.t_arm is not None
        assert f.extra["t_host_frame"] >= f.extra["t_host_pose"]
    assert cap.sidecar["sources"]["arm"]["plugin"] == "toy"


def test_arm_disconnect_keeps_frames_and_resume_completes(tmp_path, capsys):
    ref = tmp_path / "ref"
    assert main(["capture", str(_config(tmp_path)), "--out", str(ref)]) == 0
    out = tmp_path / "cap"
    cfg = _config(tmp_path, arm={"plugin": "toy", "disconnect_after_moves": 4})
    assert main(["capture", str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "lost the connection" in err and "--resume" in err and "3 complete frames" in err
    partial = read_capture(out)  # every complete frame is valid
    assert len(partial) == 3
    assert json.loads((out / "capture_summary.json").read_text())["stopped"].startswith("arm fault at pose 3")
    # Without --resume the folder is protected.
    assert main(["capture", str(_config(tmp_path)), "--out", str(out)]) == 2
    assert "--resume" in capsys.readouterr().err
    assert main(["capture", str(_config(tmp_path)), "--out", str(out), "--resume"]) == 0
    full, reference = read_capture(out), read_capture(ref)
    assert len(full) == len(reference) == N_POSES
    got, want = _poses(full), _poses(reference)
    assert sorted(got) == list(range(N_POSES))
    for k in want:  # resumed from the recorded start pose: the same poses as an uninterrupted run
        np.testing.assert_allclose(got[k], want[k], atol=1e-12)


def test_camera_drops_are_reported_and_resume_fills_them(tmp_path):
    out = tmp_path / "cap"
    # 2 reads per pose, no retry: read 4 (the first of pose 2) drops pose 2; read 12 is the second read
    # of pose 6, whose first frame is kept.
    cfg = _config(tmp_path, camera={"plugin": "flaky", "drop_reads": [4, 12]})
    assert main(["capture", str(cfg), "--out", str(out)]) == 0
    summary = json.loads((out / "capture_summary.json").read_text())
    assert [d["target"] for d in summary["dropped"]] == [2]
    assert "timed out" in summary["dropped"][0]["reason"]
    assert len(read_capture(out)) == N_POSES - 1
    # The same camera options (a resume refuses others); the 2 reads of pose 2 are not dropped.
    assert main(["capture", str(cfg), "--out", str(out), "--resume"]) == 0
    cap = read_capture(out)
    assert len(cap) == N_POSES and sorted(_poses(cap)) == list(range(N_POSES))


def test_camera_lost_stops_the_arm(tmp_path, _registry):
    reg = _registry()
    cam = reg.create("camera", "flaky", {"lost_after_reads": 6})
    arm = reg.create("arm", "toy")
    traj = TrajectoryOptions(wrist_start_deg=-60, wrist_stop_deg=60, steps=5, tilt_deg=[0, 15])
    loop = CaptureLoopOptions(settle_s=0, poll_s=0, frames_per_pose=2, retries=0)
    with cam, arm:
        with pytest.raises(HardwareError, match="device disconnected.*3 complete frames.*--resume") as info:
            run_capture(cam, arm, tmp_path / "c", cam.T_W_C(), trajectory=traj, loop=loop, show_progress=False)
        assert arm.stops >= 1 and arm.moves == 4  # stopped at pose 3, nothing moved afterwards
    assert info.value.summary.frames_total == 3
    assert len(read_capture(tmp_path / "c")) == 3


def test_protective_stop_stops_capture(tmp_path, capsys):
    out = tmp_path / "cap"
    cfg = _config(tmp_path, arm={"plugin": "toy", "protective_stop_at_move": 2})
    assert main(["capture", str(cfg), "--out", str(out)]) == 2
    assert "protective stop" in capsys.readouterr().err
    assert len(read_capture(out)) == 2


def test_fault_before_first_frame_leaves_no_capture(tmp_path, capsys):
    out = tmp_path / "cap"
    cfg = _config(tmp_path, arm={"plugin": "toy", "disconnect_after_moves": 0})
    assert main(["capture", str(cfg), "--out", str(out)]) == 2
    capsys.readouterr()
    assert not (out / "transforms.json").exists()
    assert main(["capture", str(_config(tmp_path)), "--out", str(out)]) == 0  # no --resume needed


def test_resume_with_another_trajectory_is_refused(tmp_path, capsys):
    out = tmp_path / "cap"
    cfg = _config(tmp_path, arm={"plugin": "toy", "disconnect_after_moves": 4})
    assert main(["capture", str(cfg), "--out", str(out)]) == 2
    capsys.readouterr()
    rc = main(["capture", str(_config(tmp_path)), "--out", str(out), "--resume", "-o", "capture.trajectory.steps=7"])
    assert rc == 2 and "trajectory differs" in capsys.readouterr().err


def _files_equal(a: Path, b: Path) -> None:
    for sub in ("images", "depth"):
        names = sorted(p.name for p in (a / sub).iterdir())
        assert names == sorted(p.name for p in (b / sub).iterdir())
        for n in names:
            assert (a / sub / n).read_bytes() == (b / sub / n).read_bytes(), f"{sub}/{n}"


def _replay_config(tmp_path: Path, src: Path) -> Path:
    return _config(tmp_path, camera={"plugin": "replay", "path": str(src)}, arm={"plugin": "replay", "path": str(src)})


@pytest.mark.parametrize("drops", [[], [4]])
def test_replay_reruns_a_capture_bit_identically(tmp_path, drops):
    src = tmp_path / "src"
    assert main(["capture", str(_config(tmp_path, camera={"plugin": "flaky", "drop_reads": drops})),
                 "--out", str(src)]) == 0
    again = tmp_path / "again"
    assert main(["capture", str(_replay_config(tmp_path, src)), "--out", str(again)]) == 0
    a, b = read_capture(src), read_capture(again)
    assert len(a) == len(b) == N_POSES - (1 if drops else 0)
    _files_equal(src, again)
    assert np.array_equal(a.T_W_C, b.T_W_C)
    for fa, fb in zip(a.frames, b.frames, strict=True):
        assert np.array_equal(fa.T_W_E, fb.T_W_E) and np.array_equal(fa.joints, fb.joints)
        assert (fa.t_cam, fa.t_arm, fa.extra["target"]) == (fb.t_cam, fb.t_arm, fb.extra["target"])
    tf_a = json.loads((src / "transforms.json").read_text())
    tf_b = json.loads((again / "transforms.json").read_text())
    assert tf_a == tf_b
    if drops:
        dropped = json.loads((again / "capture_summary.json").read_text())["dropped"]
        assert [d["target"] for d in dropped] == [2]


def test_capture_input_only_validates(tmp_path, capsys):
    from gautoao_core.config import load_config
    from gautoao_core.pipeline import RunContext
    from gautoao_core.stages import capture_stage

    src = tmp_path / "src"
    assert main(["capture", str(_config(tmp_path)), "--out", str(src)]) == 0
    cfg = load_config(data={"capture": {"input": str(src), "camera": {"plugin": "nonexistent"}}})
    with log_lines() as logs:
        cap = capture_stage(RunContext(cfg, None, tmp_path / "run"))
    assert len(cap) == N_POSES and any("no device is used" in m for m in logs)
    (src / "depth" / "frame_00003.png").write_bytes(b"broken")
    with pytest.raises(Exception, match="frame 3"):
        capture_stage(RunContext(cfg, None, tmp_path / "run"))


def test_replay_arm_needs_a_sidecar(tmp_path, _registry):
    arm = _registry().create("arm", "replay", {"path": str(tmp_path / "missing")})
    with pytest.raises(HardwareError, match="cannot open capture folder"):
        arm.connect()
    assert issubclass(ArmFaultError, HardwareError)


def test_frames_buffered_during_motion_are_never_kept(tmp_path):
    """A camera that hands out queued frames (host arrival before the arm was steady) first."""
    import time

    class Buffering(hw_plugins.FlakyCamera):
        fresh: list[int] = []

        def read(self, timeout_s: float = 5.0):
            n = self.reads
            f = super().read(timeout_s)
            stale = n % 3 != 2  # two queued frames, then a new one
            f.meta["t_host"] = time.monotonic() - (1.0 if stale else 0.0)
            if not stale:
                self.fresh.append(n)
            return f

    cam = Buffering(hw_plugins.FlakyCameraOptions())
    arm = hw_plugins.ToyArm(hw_plugins.ToyArmOptions())
    traj = TrajectoryOptions(wrist_start_deg=-20, wrist_stop_deg=20, steps=3, tilt_joint=None)
    loop = CaptureLoopOptions(settle_s=0.01, poll_s=0.001, frames_per_pose=1, retries=0)
    with cam, arm:
        run_capture(cam, arm, tmp_path / "c", cam.T_W_C(), trajectory=traj, loop=loop, show_progress=False)
    cap = read_capture(tmp_path / "c")
    assert len(cap) == 3 and cam.reads == 9
    for i, n in enumerate(cam.fresh):  # each kept image is the fresh read, never a queued one
        want = np.random.default_rng(n).integers(0, 256, (30, 40, 3), dtype=np.uint8)
        assert np.array_equal(cap.load_rgb(i), want)
        assert cap.frames[i].extra["t_host_frame"] >= cap.frames[i].extra["t_host_pose"]


def test_ctrl_c_stops_the_arm_and_keeps_frames(tmp_path):
    class Interrupting(hw_plugins.FlakyCamera):
        def read(self, timeout_s: float = 5.0):
            if self.reads == 2:
                raise KeyboardInterrupt
            return super().read(timeout_s)

    cam = Interrupting(hw_plugins.FlakyCameraOptions())
    arm = hw_plugins.ToyArm(hw_plugins.ToyArmOptions())
    traj = TrajectoryOptions(wrist_start_deg=-20, wrist_stop_deg=20, steps=3, tilt_joint=None)
    loop = CaptureLoopOptions(settle_s=0, poll_s=0, frames_per_pose=1, retries=0)
    with cam, arm:
        with pytest.raises(KeyboardInterrupt) as info:
            run_capture(cam, arm, tmp_path / "c", cam.T_W_C(), trajectory=traj, loop=loop, show_progress=False)
        assert arm.stops == 1
    assert info.value.summary.frames_total == 2 and "interrupted at pose 2" in info.value.summary.stopped
    assert len(read_capture(tmp_path / "c")) == 2


def test_missing_calibration_file_fails_before_any_device(tmp_path, capsys, monkeypatch):
    made = []
    monkeypatch.setattr(hw_plugins.ToyArm, "_connect", lambda self: made.append(self))
    cfg = yaml.safe_load(_config(tmp_path).read_text())
    cfg["capture"]["T_W_C_file"] = "calibration.json"
    path = tmp_path / "nocal.yaml"
    path.write_text(yaml.safe_dump(cfg))
    assert main(["capture", str(path), "--out", str(tmp_path / "cap")]) == 2
    assert "run `gautoao calibrate` first" in capsys.readouterr().err and made == []
