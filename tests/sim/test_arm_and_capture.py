"""Sim arm limits and noise, capture determinism, the demo command and its preset."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from sim_helpers import make_devices

from gautoao_core.acquisition import CaptureLoopOptions, TrajectoryOptions, run_capture
from gautoao_core.capture import read_capture
from gautoao_core.errors import JointLimitError
from gautoao_core.testing import check_arm, check_camera

REPO = Path(__file__).resolve().parents[2]
FAST_LOOP = CaptureLoopOptions(settle_s=0.0, poll_s=0.0, frames_per_pose=1)


def test_sim_devices_meet_the_contracts(sim_registry):
    cam, arm = make_devices(sim_registry)
    check_camera(cam)
    check_arm(arm)


def test_joint_limits_refuse_before_any_motion(sim_registry):
    cam, arm = make_devices(sim_registry, arm={"lower_deg": [-360, -360, -360, -360, -360, -30],
                                               "upper_deg": [360, 360, 360, 360, 360, 30]})
    with cam, arm:
        before = arm.state()
        pose_before = arm.true_T_W_E()
        clock = arm.world.clock
        q = before.joints.copy()
        q[5] = np.radians(45)
        with pytest.raises(JointLimitError, match="joint 5"):
            arm.move_joints(q)
        np.testing.assert_array_equal(arm.state().joints, before.joints)
        np.testing.assert_array_equal(arm.true_T_W_E(), pose_before)
        assert arm.world.clock == clock  # no motion time elapsed either
        q[5] = np.radians(20)
        arm.move_joints(q)
        assert abs(arm.state().joints[5] - q[5]) < 1e-12 and arm.world.clock > clock
        # A capture whose trajectory leaves the limits is refused before the first motion.
        q_start = arm.state().joints.copy()
        with pytest.raises(JointLimitError, match="not reachable"):
            run_capture(cam, arm, _tmp(), cam.T_W_C(),
                        trajectory=TrajectoryOptions(wrist_start_deg=-40, wrist_stop_deg=40, steps=5, tilt_joint=None),
                        loop=FAST_LOOP, show_progress=False)
        np.testing.assert_array_equal(arm.state().joints, q_start)


def _tmp():
    import tempfile

    return Path(tempfile.mkdtemp(prefix="sim-limits-")) / "cap"


def test_wrist_and_tilt_really_turn_the_object(sim_registry):
    cam, arm = make_devices(sim_registry, arm={"noise_strength": 0.0})
    with cam, arm:
        T0 = arm.state().T_W_E
        q = arm.state().joints.copy()
        q[5] += np.radians(90)
        arm.move_joints(q)
        T1 = arm.state().T_W_E
        q[4] += np.radians(25)
        arm.move_joints(q)
        T2 = arm.state().T_W_E
    # Wrist 3 spins about the tool z axis: the TCP stays put, z axis unchanged, x axis turned 90 deg.
    np.testing.assert_allclose(T1[:3, 3], T0[:3, 3], atol=1e-9)
    np.testing.assert_allclose(T1[:3, 2], T0[:3, 2], atol=1e-9)
    assert abs(T1[:3, 0] @ T0[:3, 0]) < 1e-9
    # Wrist 2 tilts the tool axis by 25 deg.
    assert np.degrees(np.arccos(T2[:3, 2] @ T1[:3, 2])) == pytest.approx(25.0, abs=1e-6)


def _capture(reg, out, camera=None, arm=None, steps=3):
    cam, a = make_devices(reg, camera=camera, arm=arm)
    with cam, a:
        return run_capture(cam, a, out, cam.T_W_C(), trajectory=TrajectoryOptions(steps=steps, tilt_deg=[0.0, 25.0]),
                           loop=FAST_LOOP, show_progress=False)


def _without_host_times(path):
    data = json.loads(path.read_text())
    for f in data.get("frames", []):
        for key in [k for k in f if k.startswith("t_host")]:  # host-clock instants of the capture loop
            del f[key]
    return data


def test_same_seed_gives_the_same_capture(sim_registry, tmp_path):
    from gautoao_plugins.sim.scene import reset_worlds

    _capture(sim_registry, tmp_path / "a")
    reset_worlds()
    _capture(sim_registry, tmp_path / "b")
    reset_worlds()
    _capture(sim_registry, tmp_path / "c", camera={"seed": 1})
    files = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*.png"))
    assert len(files) == 3 * 6  # images, depth, labels for 6 frames
    for rel in files + [Path("labels.json"), Path("transforms.json")]:
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel
    # The sidecar differs only in the host-clock instants the capture loop records.
    assert _without_host_times(tmp_path / "a" / "gautoao_capture.json") == \
        _without_host_times(tmp_path / "b" / "gautoao_capture.json")
    # Another sensor seed: other noise, same geometry and labels.
    a, c = tmp_path / "a", tmp_path / "c"
    assert (a / "depth/frame_00000.png").read_bytes() != (c / "depth/frame_00000.png").read_bytes()
    assert (a / "labels/frame_00000.png").read_bytes() == (c / "labels/frame_00000.png").read_bytes()
    cap = read_capture(a)
    assert cap.ground_truth.object == "sunflowers" and cap.load_labels(0) is not None


def test_preset_shipped_in_the_package_equals_configs_copy():
    from gautoao_core.config import preset_path

    assert preset_path().read_bytes() == (REPO / "configs" / "demo.yaml").read_bytes()


def test_demo_preset_smoke_runs_on_a_cut_down_size(tmp_path, capsys):
    from gautoao_core.cli import main

    out = tmp_path / "run"
    rc = main(["demo", "--out", str(out), "-o", "capture.camera.width=80", "-o", "capture.camera.height=60",
               "-o", "capture.trajectory.steps=2"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert str(out) in printed
    cap = read_capture(out / "capture")  # full validation of every file
    assert len(cap) == 4 and cap.intrinsics.width == 80
    info = cap.ground_truth
    assert info.description == "a bouquet of sunflowers"
    tasks = [t.model_dump() for t in info.tasks]
    assert {"task": "enjoy it", "part": "blossoms"} in tasks and {"task": "put it into the vase", "part": "stems"} in tasks
    labels = [cap.load_labels(i) for i in range(len(cap))]
    assert all(lab is not None and (lab >= 10).any() for lab in labels)
    assert (out / "config.yaml").exists() and (out / "run.json").exists()


def test_demo_object_option_selects_another_object(tmp_path):
    from gautoao_core.cli import main

    rc = main(["demo", "--out", str(tmp_path / "r"), "--object", "mug", "-o", "capture.camera.width=64",
               "-o", "capture.camera.height=48", "-o", "capture.trajectory.steps=1", "-o", "capture.trajectory.tilt_deg=[0]"])
    assert rc == 0
    assert read_capture(tmp_path / "r" / "capture").ground_truth.object == "mug"
    assert main(["demo", "--out", str(tmp_path / "bad"), "--object", "teapot"]) == 2


def test_noise_options_change_the_reported_pose_not_the_true_one(sim_registry):
    ideal = sim_registry.create("arm", "sim", {"noise_strength": 0.0, "world": "a"})
    noisy = sim_registry.create("arm", "sim", {"world": "b", "hand_eye_error_mm": 5.0, "hand_eye_error_deg": 0.0,
                                               "kinematic_error_mm": 0.0, "kinematic_error_deg": 0.0})
    with ideal, noisy:
        np.testing.assert_array_equal(ideal.true_T_W_E(), noisy.true_T_W_E())
        np.testing.assert_allclose(ideal.state().T_W_E, ideal.true_T_W_E(), atol=1e-12)
        err = noisy.state().T_W_E[:3, 3] - noisy.true_T_W_E()[:3, 3]
        assert np.linalg.norm(err) * 1000 == pytest.approx(5.0, abs=1e-6)  # exactly the documented mm


def test_bench_sim_quick_runs(capsys):
    from gautoao_core.cli import main

    assert main(["bench", "sim", "--quick", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["what"].split()[0] for r in rows] == ["frame", "demo"]
    assert all(r["seconds"] > 0 and "ok" in r for r in rows)
