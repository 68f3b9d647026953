"""Eye-to-hand calibration: solver on exact board poses, and `gautoao calibrate` end to end on
rendered ChArUco views (the toy arm holds the board in front of a synthetic camera)."""

from __future__ import annotations

import json

import hw_plugins
import numpy as np
import pytest
import yaml
from gautoao_plugins.ur_rtde.kinematics import flange_pose

from gautoao_core.calibration import (
    BoardOptions,
    CalibrationError,
    CalibrationOptions,
    load_T_W_C,
    make_board,
    solve_eye_to_hand,
)
from gautoao_core.cli import main
from gautoao_core.errors import ConfigError
from gautoao_core.geometry import invert, make_T, rotvec_to_matrix
from gautoao_core.registry import load_registry

T_E_B = make_T(rotvec_to_matrix([0, 0, 0.1]), [-0.105, -0.075, 0.03])  # board 3 cm past the TCP


def _true_T_W_C() -> np.ndarray:
    """A camera 45 cm in front of the board at the home pose, slightly rotated."""
    T_W_B = flange_pose("ur3", hw_plugins.Q_HOME) @ hw_plugins.TCP @ T_E_B
    centre = T_W_B @ np.array([0.105, 0.075, 0.0, 1.0])
    xb, zb = T_W_B[:3, 0], T_W_B[:3, 2]
    R = np.column_stack([xb, np.cross(zb, xb), zb]) @ rotvec_to_matrix([0.05, -0.08, 0.03])
    return make_T(R, centre[:3] - 0.45 * R[:, 2])


def _errors(T: np.ndarray, T_true: np.ndarray) -> tuple[float, float]:
    """(translation error mm, rotation error deg)."""
    dR = T[:3, :3].T @ T_true[:3, :3]
    return (float(np.linalg.norm(T[:3, 3] - T_true[:3, 3]) * 1000),
            float(np.degrees(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1, 1)))))


def _arm_poses() -> list[np.ndarray]:
    poses = []
    for off in CalibrationOptions().offsets_deg:
        q = hw_plugins.Q_HOME.copy()
        q[[3, 4, 5]] += np.radians(off)
        poses.append(flange_pose("ur3", q) @ hw_plugins.TCP)
    return poses


def _pnp_from_projected_corners(T_C_B: np.ndarray, K: np.ndarray) -> np.ndarray:
    import cv2

    obj = make_board(BoardOptions()).getChessboardCorners().astype(np.float64)
    rvec, _ = cv2.Rodrigues(T_C_B[:3, :3])
    img, _ = cv2.projectPoints(obj, rvec, T_C_B[:3, 3], K, np.zeros(5))
    ok, r, t = cv2.solvePnP(obj, img, K, np.zeros(5), flags=cv2.SOLVEPNP_IPPE)
    r, t = cv2.solvePnPRefineLM(obj, img, K, np.zeros(5), r, t)
    return make_T(cv2.Rodrigues(r)[0], t.reshape(3))


@pytest.mark.parametrize("method", ["park", "tsai", "horaud", "daniilidis"])
def test_solver_recovers_T_W_C_from_projected_corners(method):
    T_W_C = _true_T_W_C()
    K = np.array([[1000.0, 0, 639.5], [0, 1000.0, 479.5], [0, 0, 1]])
    T_W_E = _arm_poses()
    T_C_B = [_pnp_from_projected_corners(invert(T_W_C) @ T @ T_E_B, K) for T in T_W_E]
    res = solve_eye_to_hand(T_W_E, T_C_B, method)
    dt, dr = _errors(res.T_W_C, T_W_C)
    assert dt < 1.0 and dr < 0.1, (dt, dr)
    dt_b, dr_b = _errors(res.T_E_B, T_E_B)
    assert dt_b < 1.0 and dr_b < 0.1
    assert res.rot_rms_deg < 0.01 and res.trans_rms_mm < 0.05  # consistent views: tiny residuals


def test_residuals_grow_with_noise():
    rng = np.random.default_rng(3)
    T_W_C = _true_T_W_C()
    T_W_E = _arm_poses()
    clean = [invert(T_W_C) @ T @ T_E_B for T in T_W_E]
    noisy = [make_T(rotvec_to_matrix(rng.normal(0, np.radians(0.5), 3)) @ T[:3, :3],
                    T[:3, 3] + rng.normal(0, 0.002, 3)) for T in clean]
    a, b = solve_eye_to_hand(T_W_E, clean), solve_eye_to_hand(T_W_E, noisy)
    assert b.rot_rms_deg > 0.2 > a.rot_rms_deg and b.trans_rms_mm > 1.0 > a.trans_rms_mm
    with pytest.raises(CalibrationError, match="at least 3 views"):
        solve_eye_to_hand(T_W_E[:2], clean[:2])


@pytest.fixture
def calib_config(tmp_path, monkeypatch):
    def reg():
        r = load_registry()
        r.register_plugin(hw_plugins, distribution="gautoao-tests")
        return r

    monkeypatch.setattr("gautoao_core.commands.calibrate.registry", reg)
    monkeypatch.setattr("gautoao_core.commands.capture.registry", reg)
    cfg = {"stages": ["capture"], "capture": {
        "camera": {"plugin": "board_view", "T_W_C": _true_T_W_C().tolist(), "T_E_B": T_E_B.tolist()},
        "arm": {"plugin": "toy"}, "loop": {"settle_s": 0, "poll_s": 0, "frames_per_pose": 1}}}
    path = tmp_path / "calib.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def test_calibrate_command_end_to_end(calib_config, tmp_path, capsys):
    out = tmp_path / "calibration.json"
    assert main(["calibrate", str(calib_config), "--out", str(out), "--images", str(tmp_path / "views")]) == 0
    text = capsys.readouterr().out
    assert "T_W_C_file: " in text and "13 of 13 views used" in text
    saved = json.loads(out.read_text())
    dt, dr = _errors(np.asarray(saved["T_W_C"]), _true_T_W_C())
    assert dt < 1.0 and dr < 0.1, (dt, dr)  # from rendered images, detection included
    assert saved["residuals"]["translation_rms_mm"] < 3.0
    assert len(list((tmp_path / "views").glob("calib_*.png"))) == 13
    np.testing.assert_array_equal(load_T_W_C(out), np.asarray(saved["T_W_C"]))

    # The file is what a capture config names; the capture records exactly that T_W_C.
    cfg = yaml.safe_load(calib_config.read_text())
    cfg["capture"]["camera"] = {"plugin": "flaky"}
    cfg["capture"]["T_W_C_file"] = out.name
    cfg["capture"]["trajectory"] = {"steps": 2, "tilt_joint": None, "wrist_start_deg": -10, "wrist_stop_deg": 10}
    cap_cfg = tmp_path / "cap.yaml"
    cap_cfg.write_text(yaml.safe_dump(cfg))
    assert main(["capture", str(cap_cfg), "--out", str(tmp_path / "cap")]) == 0
    side = json.loads((tmp_path / "cap" / "gautoao_capture.json").read_text())
    np.testing.assert_array_equal(np.asarray(side["T_W_C"]), np.asarray(saved["T_W_C"]))
    assert side["sources"]["T_W_C_from"].endswith("calibration.json")


def test_calibration_over_threshold_is_not_saved(calib_config, tmp_path, capsys):
    out = tmp_path / "calibration.json"
    rc = main(["calibrate", str(calib_config), "--out", str(out), "--max-translation-mm", "0.001"])
    assert rc == 2 and not out.exists()
    assert "was not written" in capsys.readouterr().err
    report = json.loads((tmp_path / "calibration.report.json").read_text())
    assert report["accepted"] is False and len(report["views"]) == 13


def test_wrong_board_is_reported(calib_config, tmp_path, capsys):
    rc = main(["calibrate", str(calib_config), "--out", str(tmp_path / "c.json"), "--dictionary", "DICT_4X4_50"])
    assert rc == 2 and "the board was found in 0 of 13 views" in capsys.readouterr().err


def test_load_T_W_C_errors(tmp_path):
    with pytest.raises(ConfigError, match="run `gautoao calibrate` first"):
        load_T_W_C(tmp_path / "none.json")
    (tmp_path / "bad.json").write_text(json.dumps({"T_W_C": np.eye(4).tolist()[:3]}))
    with pytest.raises(ConfigError, match="not a rigid 4x4"):
        load_T_W_C(tmp_path / "bad.json")


def test_calibrate_dry_run_with_the_ur_arm_solves_nothing(calib_config, tmp_path, capsys, fake_rtde):
    """The real ur_rtde plugin in dry run (receive side on the fake controller): motions printed only."""
    from gautoao_core.geometry import T_to_ur_pose

    q = hw_plugins.Q_HOME
    fake_rtde.send("q " + " ".join(map(repr, q.tolist())))
    fake_rtde.send("pose " + " ".join(map(repr, T_to_ur_pose(flange_pose("ur3", q) @ hw_plugins.TCP).tolist())))
    cfg = yaml.safe_load(calib_config.read_text())
    cfg["capture"]["camera"] = {"plugin": "flaky"}
    cfg["capture"]["arm"] = {"plugin": "ur_rtde", "host": fake_rtde.host, "dry_run": True}
    path = tmp_path / "dry.yaml"
    path.write_text(yaml.safe_dump(cfg))
    out = tmp_path / "calibration.json"
    assert main(["calibrate", str(path), "--out", str(out)]) == 0
    text, err = capsys.readouterr()
    assert err.count("[ur_rtde] dry run: moveJ") == 14  # 13 poses and the return to the start
    assert "no calibration computed" in text and not out.exists()
