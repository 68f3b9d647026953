"""Presets, availability checks and kinematics of the hardware plugins."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from gautoao_core.cli import main
from gautoao_core.registry import load_registry

REPO = Path(__file__).resolve().parents[2]


def test_ur3_d435i_preset_validates_once_calibrated(capsys, calibrated_preset):
    # Before `gautoao calibrate` there is no calibration.json: validate refuses what run would refuse.
    assert main(["config", "validate", str(REPO / "configs" / "ur3_d435i.yaml")]) == 2
    assert "run `gautoao calibrate` first" in capsys.readouterr().err
    assert main(["config", "validate", str(calibrated_preset("ur3_d435i.yaml"))]) == 0
    assert "valid" in capsys.readouterr().out


def test_preset_names_the_real_plugins(calibrated_preset):
    from gautoao_core.config import load_config, resolve

    cfg = resolve(load_config(calibrated_preset("ur3_d435i.yaml")), load_registry())
    assert (cfg.capture.camera.plugin, cfg.capture.arm.plugin) == ("realsense", "ur_rtde")
    assert cfg.capture.arm.options.max_speed <= 0.5 and cfg.capture.arm.options.dry_run is False
    assert cfg.capture.T_W_C_file == Path("calibration.json")


def test_bad_arm_options_are_reported_with_their_path(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("stages: [capture]\ncapture:\n  arm: {plugin: ur_rtde, max_speed: 9, workspace_min: [0, 0, 1]}\n")
    assert main(["config", "validate", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert "capture.arm.max_speed" in err


@pytest.mark.parametrize("name, kind, module", [("realsense", "camera", "pyrealsense2"),
                                                ("ur_rtde", "arm", "rtde_receive")])
def test_check_reports_missing_package(monkeypatch, name, kind, module):
    spec = load_registry().get(kind, name)
    assert spec.availability() == (True, "")  # installed here
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda n, *a: None if n == module else real(n, *a))
    ok, reason = spec.availability()
    assert not ok and "pip install 'gautoao[" in reason


def test_plugin_modules_import_no_sdk():
    import subprocess
    import sys

    code = ("import sys, gautoao_plugins.realsense, gautoao_plugins.ur_rtde, gautoao_plugins.replay; "
            "print(any(m in sys.modules for m in ('pyrealsense2', 'rtde_receive', 'rtde_control', 'cv2')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_ur_forward_kinematics_matches_published_zero_pose():
    from gautoao_plugins.ur_rtde.kinematics import flange_pose

    # UR5 at all joints zero: flange at (-a2 - a3, d4 + d6, d1 - d5) in the controller's base frame.
    np.testing.assert_allclose(flange_pose("ur5", np.zeros(6))[:3, 3], [0.81725, 0.19145, -0.005491], atol=1e-6)
    T = flange_pose("ur3", np.array([0.3, -1.0, 1.2, -1.5, -1.2, 0.7]))
    assert np.abs(T[:3, :3].T @ T[:3, :3] - np.eye(3)).max() < 1e-12
