"""Poses at float precision are data, not bad input: within geometry.ORTHONORMAL_TOL (1e-3) of rigid
they are accepted and orthonormalised (the largest correction is recorded); beyond it refused."""

from __future__ import annotations

import json

import numpy as np
import pytest
from log_capture import log_lines

from gautoao_core.capture import SIDECAR, TRANSFORMS, read_capture
from gautoao_core.errors import CaptureError
from gautoao_core.geometry import CV_TO_GL, ORTHONORMAL_TOL, invert, nearest_rigid, rigidity_error
from gautoao_core.reconstruct.synthetic import write_synthetic_capture


def _skew(T: np.ndarray, error: float, seed: int = 0) -> np.ndarray:
    """T with its rotation times (I + S), S symmetric: rigidity_error(result) ~ 2 max|S| = ``error``."""
    rng = np.random.default_rng(seed)
    S = rng.uniform(-1, 1, (3, 3))
    S = (S + S.T) / 2
    S *= error / 2 / np.abs(S).max()
    out = T.copy()
    out[:3, :3] = T[:3, :3] @ (np.eye(3) + S)
    return out


@pytest.fixture(scope="module")
def capture_dir(tmp_path_factory):
    return write_synthetic_capture(tmp_path_factory.mktemp("cap") / "capture", 3, 16, 12)


def _copy(src, dst, drop_sidecar):
    import shutil

    shutil.copytree(src, dst)
    if drop_sidecar:  # a plain nerfstudio folder, as a public benchmark converts to
        (dst / SIDECAR).unlink()
    return dst


def test_a_benchmark_pose_with_float_precision_error_is_accepted_and_orthonormalised(capture_dir, tmp_path):
    root = _copy(capture_dir, tmp_path / "c", drop_sidecar=True)
    tf = json.loads((root / TRANSFORMS).read_text())
    true = np.asarray(tf["frames"][1]["transform_matrix"])
    skewed = _skew(true, 1.44e-4)
    assert rigidity_error(skewed) == pytest.approx(1.44e-4, rel=0.05)
    tf["frames"][1]["transform_matrix"] = skewed.tolist()
    (root / TRANSFORMS).write_text(json.dumps(tf))
    cap = read_capture(root)
    T = cap.frames[1].T_E_C
    assert rigidity_error(T) < 1e-12 and np.linalg.det(T[:3, :3]) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(T, true @ CV_TO_GL, atol=2e-4)  # the nearest rotation: close to the true one
    assert 1e-5 < cap.pose_correction < 2e-4
    # the untouched frames stay bit for bit
    assert read_capture(capture_dir).frames[0].T_E_C.tobytes() == cap.frames[0].T_E_C.tobytes()
    assert read_capture(capture_dir).pose_correction == 0.0


def test_a_consistent_float_precision_arm_pose_is_accepted_with_the_sidecar(capture_dir, tmp_path):
    root = _copy(capture_dir, tmp_path / "c", drop_sidecar=False)
    side = json.loads((root / SIDECAR).read_text())
    tf = json.loads((root / TRANSFORMS).read_text())
    T_W_C = np.asarray(side["T_W_C"])
    T_W_E = _skew(np.asarray(side["frames"][2]["T_W_E"]), 4e-4, seed=1)
    side["frames"][2]["T_W_E"] = T_W_E.tolist()
    tf["frames"][2]["transform_matrix"] = (invert(T_W_E) @ T_W_C @ CV_TO_GL).tolist()  # as the writer stores it
    (root / SIDECAR).write_text(json.dumps(side))
    (root / TRANSFORMS).write_text(json.dumps(tf))
    cap = read_capture(root)
    f = cap.frames[2]
    assert rigidity_error(f.T_W_E) < 1e-12 and rigidity_error(f.T_E_C) < 1e-12
    assert 1e-5 < cap.pose_correction < 1e-3


@pytest.mark.parametrize("error", [5e-3, 2 * ORTHONORMAL_TOL])
def test_beyond_the_tolerance_a_pose_is_refused(capture_dir, tmp_path, error):
    root = _copy(capture_dir, tmp_path / "c", drop_sidecar=True)
    tf = json.loads((root / TRANSFORMS).read_text())
    tf["frames"][0]["transform_matrix"] = _skew(np.asarray(tf["frames"][0]["transform_matrix"]), error).tolist()
    (root / TRANSFORMS).write_text(json.dumps(tf))
    with pytest.raises(CaptureError, match=r"frame 0 .*transform_matrix: not a rigid transform \(error .* > 0.001"):
        read_capture(root)


def test_nearest_rigid_is_the_svd_projection():
    rng = np.random.default_rng(3)
    from scipy.spatial.transform import Rotation

    R = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, [0.1, -0.2, 0.3]
    skewed = _skew(T, 8e-4, seed=4)
    fixed, change = nearest_rigid(skewed)
    assert rigidity_error(fixed) < 1e-12 and change == pytest.approx(np.abs(fixed - skewed).max())
    np.testing.assert_array_equal(fixed[:3, 3], T[:3, 3])
    # no rotation is nearer (in the Frobenius norm) to the skewed block than the one it returns
    d = np.linalg.norm(fixed[:3, :3] - skewed[:3, :3])
    for _ in range(200):
        other = Rotation.from_rotvec(rng.normal(scale=1e-3, size=3)).as_matrix() @ fixed[:3, :3]
        assert np.linalg.norm(other - skewed[:3, :3]) >= d - 1e-12


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:.*The TBB threading layer:numba.core.errors.NumbaWarning")
def test_the_run_records_the_largest_correction(capture_dir, tmp_path):
    from gautoao_core.config import load_config
    from gautoao_core.pipeline import run_pipeline
    from gautoao_core.reconstruct.scene import load_scene
    from gautoao_core.registry import load_registry

    root = _copy(capture_dir, tmp_path / "c", drop_sidecar=True)
    tf = json.loads((root / TRANSFORMS).read_text())
    tf["frames"][1]["transform_matrix"] = _skew(np.asarray(tf["frames"][1]["transform_matrix"]), 1.44e-4).tolist()
    (root / TRANSFORMS).write_text(json.dumps(tf))
    cfg = load_config(data={"stages": ["reconstruct"], "capture": {"input": str(root)},
                            "reconstruct": {"iterations": 2, "splatter": {"plugin": "cpu", "threads": 1},
                                            "fit": {"init_max_points": 100}, "lift": {"mode": "none"}}})
    with log_lines() as logs:
        run_pipeline(cfg, load_registry(), tmp_path / "run")
    rec = load_scene(tmp_path / "run" / "scene").meta.pose_orthonormalisation
    assert rec["largest_correction"] == read_capture(root).pose_correction > 1e-5
    assert rec["tolerance"] == ORTHONORMAL_TOL
    assert any("re-orthonormalised" in ln and f"{rec['largest_correction']:.2e}" in ln for ln in logs)


def test_the_writer_stores_a_float_precision_arm_pose_as_rigid_and_refuses_a_skewed_one(tmp_path):
    """A converter or camera loop hands the writer a tracker's float32 pose: it is written as the
    nearest rigid transform (the files hold rigid poses); beyond the tolerance it is refused."""
    from gautoao_core.capture import CaptureWriter
    from gautoao_core.types import ArmState, Frame, Intrinsics

    intr = Intrinsics(16, 12, 20.0, 20.0, 8.0, 6.0)
    writer = CaptureWriter(tmp_path / "cap", intr, _skew(np.eye(4), 1.44e-4, seed=1))
    assert rigidity_error(writer.T_W_C) < 1e-12
    frame = Frame(rgb=np.zeros((12, 16, 3), np.uint8), depth=np.full((12, 16), 0.5, np.float32), K=intr.K,
                  timestamp=0.0)
    T = np.eye(4)
    T[:3, 3] = (0.1, 0.2, 0.3)
    writer.write_frame(frame, ArmState(T_W_E=_skew(T, 1.44e-4), joints=np.zeros(6), timestamp=0.0))
    cap = read_capture(tmp_path / "cap")
    assert rigidity_error(cap.frames[0].T_W_E) < 1e-12
    np.testing.assert_allclose(cap.frames[0].T_W_E, T, atol=2e-4)
    with pytest.raises(CaptureError, match="not a rigid transform"):
        writer.write_frame(frame, ArmState(T_W_E=_skew(T, 5e-3), joints=np.zeros(6), timestamp=1.0))
    with pytest.raises(CaptureError, match="T_W_C is not a rigid transform"):
        CaptureWriter(tmp_path / "cap2", intr, _skew(np.eye(4), 5e-3))
