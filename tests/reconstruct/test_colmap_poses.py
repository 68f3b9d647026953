"""`gautoao capture poses` with the colmap pose estimator on a rendered capture with known poses.

The capture is the stand-in of :mod:`gautoao_plugins.colmap.testscene` (a textured box and
sphere turning in front of a static camera, a textured static wall behind); its transform_matrix
entries and sidecar are stripped before the estimator sees it, and the true T_E_C are kept.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from gautoao_plugins.colmap.testscene import BOX_C, N_FRAMES, H, W, pose_errors, strip_poses, write_textured_capture

from gautoao_core.capture import POSE_SOURCE_KEY, SIDECAR, TRANSFORMS, read_capture
from gautoao_core.cli import main
from gautoao_core.errors import CaptureError, MissingDependencyError

# Not imported here: COLMAP runs in a child process (the estimator's `isolate` option), so pycolmap's
# bundled libraries never enter the test process.
pytestmark = pytest.mark.skipif(importlib.util.find_spec("pycolmap") is None, reason="pycolmap not installed")


def _digest(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def posable(tmp_path_factory) -> tuple[Path, np.ndarray]:
    """(capture folder without poses, true T_E_C (N, 4, 4))."""
    root, truth = write_textured_capture(tmp_path_factory.mktemp("colmap") / "src")
    strip_poses(root)
    return root, truth


@pytest.fixture(scope="module")
def posed(posable, tmp_path_factory) -> tuple[Path, dict[str, str], float]:
    """`gautoao capture poses SRC --out DST`: (DST, SRC digest before the run, seconds)."""
    import time

    src, _ = posable
    before = _digest(src)
    dst = tmp_path_factory.mktemp("colmap-out") / "posed"
    t0 = time.perf_counter()
    assert main(["capture", "poses", str(src), "--out", str(dst), "--estimator", "colmap",
                 "--set", "num_threads=2"]) == 0
    return dst, before, time.perf_counter() - t0


# ----------------------------------------------------------------------------- tests
def test_pose_less_capture_is_refused_by_default_and_read_on_request(posable):
    src, _ = posable
    with pytest.raises(CaptureError, match="capture poses"):
        read_capture(src)
    cap = read_capture(src, verify="none", require_poses=False)
    assert len(cap) == N_FRAMES and not cap.has_poses and all(f.T_E_C is None for f in cap.frames)


def test_colmap_poses_match_the_truth_at_metric_scale(posable, posed):
    _, truth = posable
    dst, _, seconds = posed
    cap = read_capture(dst)  # strict: every frame has a rigid transform_matrix
    assert len(cap) == N_FRAMES and cap.has_poses
    T = np.stack([f.T_E_C for f in cap.frames])
    dist = np.linalg.norm(truth[:, :3, 3] - BOX_C, axis=1).mean()  # camera-to-object distance, ~0.22 m

    # Aligned to the truth (the SfM frame is not E): rotation from the orientations, then scale and
    # translation from the camera centres.
    e = pose_errors(T, truth)
    print(f"colmap poses: centre error max {e['centre_err_max_mm']:.2f} mm, mean {e['centre_err_mean_mm']:.2f} mm; "
          f"rotation max {e['rot_err_max_deg']:.3f} deg; alignment scale {e['scale']:.4f}; {seconds:.1f} s")
    assert e["centre_err_max_mm"] < 10 * dist, f"camera-centre error {e['centre_err_max_mm']:.2f} mm (> 1% of distance)"
    assert e["rot_err_max_deg"] < 1.0
    # Metric scale comes from the depth maps, not from the alignment: the fitted scale must be ~1
    # and the centres must agree as well without it.
    assert abs(e["scale"] - 1.0) < 0.02, f"scale off by {100 * (e['scale'] - 1):.2f}%"
    assert e["centre_err_max_mm_metric"] < 10 * dist

    src = json.loads((dst / TRANSFORMS).read_text())[POSE_SOURCE_KEY]
    assert src["estimator"] == "colmap" and src["report"]["registered"] == N_FRAMES
    assert src["report"]["mask_source"] == "masks"
    assert "NOT the end-effector frame" in src["report"]["frame"]
    assert not (dst / SIDECAR).exists()


def test_source_capture_untouched_and_output_complete(posable, posed):
    src, _ = posable
    dst, before, _ = posed
    assert _digest(src) == before
    assert sorted(p.name for p in (dst / "images").iterdir()) == sorted(p.name for p in (src / "images").iterdir())
    for sub in ("depth", "masks", "labels"):
        assert len(list((dst / sub).iterdir())) == N_FRAMES
    assert (dst / "labels.json").exists()
    assert not [p for p in dst.parent.iterdir() if p.name.startswith(".")]  # no temporary folder left


def test_existing_output_is_refused(posable, posed, capsys):
    src, _ = posable
    dst, _, _ = posed
    before = _digest(dst)
    assert main(["capture", "poses", str(src), "--out", str(dst)]) == 2
    assert "not empty" in capsys.readouterr().err
    assert _digest(dst) == before


def test_estimator_keeps_pycolmap_out_of_the_caller(posed):
    import sys

    assert "pycolmap" not in sys.modules


def test_posed_capture_reconstructs(posable, posed, registry):
    # The cpu splatter's numba kernels module sets numba's threading-layer order (OpenMP before an old
    # TBB); its `threads` option queries numba before that module is imported, so import it first
    # (alone, this test would otherwise hit numba's TBB warning).
    import gautoao_core.splat._numba_kernels  # noqa: F401
    from gautoao_core.config import load_config
    from gautoao_core.reconstruct.config import ReconstructConfig
    from gautoao_core.reconstruct.stage import build_scene

    dst, _, _ = posed
    cfg = load_config(data={"reconstruct": {"iterations": 15, "splatter": {"plugin": "cpu", "threads": 1},
                                            "fit": {"downscale": 4, "init_max_points": 1500},
                                            "lift": {"mode": "none"}}})
    rc: ReconstructConfig = cfg.reconstruct
    res = build_scene(read_capture(dst, verify="header"), rc, registry, scene_dir=dst.parent / "scene",
                      preprocess_dir=None)
    assert len(res.model) > 100 and (dst.parent / "scene" / "point_cloud.ply").exists()
    assert res.meta.pose_source is not None and res.meta.pose_source["estimator"] == "colmap"
    assert "not the end-effector frame" in res.meta.frame
    # The depth fused with the estimated poses has the object's true size (RMS radius, which does
    # not depend on the frame's orientation) only if the poses are metric and consistent.
    from gautoao_core.reconstruct.init import fused_cloud

    _, truth = posable

    def rms_radius(T_E_C: np.ndarray) -> float:
        pts = fused_cloud(res.views, T_E_C, max_points=5000).points.astype(np.float64)
        return float(np.sqrt(((pts - pts.mean(0)) ** 2).sum(1).mean()))

    assert rms_radius(res.views.T_E_C) == pytest.approx(rms_radius(truth), rel=0.02)


@pytest.fixture(scope="module")
def spoiled(posable, tmp_path_factory) -> Path:
    """12 frames: 10 consecutive good views (15 deg apart) and 2 views replaced by noise (they cannot register)."""
    from gautoao_core.capture import atomic_write_png

    src, _ = posable
    root = tmp_path_factory.mktemp("spoiled") / "src"
    shutil.copytree(src, root)
    tf = json.loads((root / TRANSFORMS).read_text())
    tf["frames"] = tf["frames"][:12]
    (root / TRANSFORMS).write_text(json.dumps(tf))
    rng = np.random.default_rng(1)
    for i in (10, 11):
        atomic_write_png(root / tf["frames"][i]["file_path"], rng.integers(0, 256, (H, W, 3), dtype=np.uint8))
    return root


def test_unregistered_frames_error_names_them(spoiled, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["capture", "poses", str(spoiled), "--out", str(out), "--set", "min_registered_fraction=0.5"]) == 2
    err = capsys.readouterr().err
    assert "did not register" in err and "frame_00010" in err and "frame_00011" in err
    assert not out.exists() and not list(tmp_path.glob(".out*"))  # no half capture


def test_too_few_registered_frames_is_a_clear_error(spoiled, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["capture", "poses", str(spoiled), "--out", str(out), "--set", "on_unregistered=drop",
                 "--set", "min_registered_fraction=0.9"]) == 2
    err = capsys.readouterr().err
    assert "only 10 of 12 frames registered" in err and "min_registered_fraction" in err
    assert not out.exists()


def test_unregistered_frames_dropped_on_request(spoiled, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["capture", "poses", str(spoiled), "--out", str(out), "--set", "on_unregistered=drop",
                 "--set", "min_registered_fraction=0.5", "--set", "mask_source=depth",
                 "--set", "matcher=sequential"]) == 0
    assert "did not register" in capsys.readouterr().err
    cap = read_capture(out)
    assert [f.name for f in cap.frames] == [f"frame_{i:05d}" for i in range(10)]
    rep = json.loads((out / TRANSFORMS).read_text())[POSE_SOURCE_KEY]["report"]
    assert rep["unregistered"] == ["frame_00010", "frame_00011"] and rep["mask_source"] == "depth"


def test_contract_on_a_subset(spoiled, registry):
    from gautoao_core.testing import check_pose_estimator

    cap = read_capture(spoiled, require_poses=False)
    est = check_pose_estimator(registry.create("pose_estimator", "colmap", {"num_threads": 2}), cap, [9, *range(9)])
    assert est.registered.all() and est.report["frames"] == 10
    # Gauge: the first registered frame of the request defines the axes (here frame 9, listed first).
    assert np.allclose(est.T_E_C[0, :3, :3], np.eye(3), atol=1e-9)


def test_missing_pycolmap_names_the_extra(monkeypatch, posable, tmp_path, capsys):
    import sys

    from gautoao_plugins.colmap import ColmapOptions
    from gautoao_plugins.colmap.estimator import ColmapPoseEstimator

    from gautoao_core.registry import load_registry

    monkeypatch.setitem(sys.modules, "pycolmap", None)  # import pycolmap -> ImportError
    with pytest.raises(MissingDependencyError, match=r"pycolmap.*gautoao\[colmap\]") as info:
        ColmapPoseEstimator(ColmapOptions())
    assert info.value.extra == "colmap"
    ok, reason = load_registry().get("pose_estimator", "colmap").availability()
    assert not ok and "gautoao[colmap]" in reason
    src, _ = posable
    assert main(["capture", "poses", str(src), "--out", str(tmp_path / "out")]) == 2
    assert "gautoao[colmap]" in capsys.readouterr().err


def test_bad_estimator_option_is_reported(posable, tmp_path, capsys):
    src, _ = posable
    assert main(["capture", "poses", str(src), "--out", str(tmp_path / "o"), "--set", "matcher=nearest"]) == 2
    assert "matcher" in capsys.readouterr().err


def test_bench_poses_quick(capsys):
    assert main(["bench", "poses", "--quick", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["scene"] for r in rows] == ["rendered"]
    assert rows[0]["registered"] == 12 and rows[0]["rot_err_max_deg"] < 1.0 and abs(rows[0]["scale"] - 1) < 0.02


def test_capture_command_forms_are_kept_apart(tmp_path, capsys):
    assert main(["capture", "poses", "--out", str(tmp_path / "o")]) == 2
    assert "gautoao capture poses SRC --out DST" in capsys.readouterr().err
    assert main(["capture", str(tmp_path / "run.yaml"), str(tmp_path / "src"), "--out", str(tmp_path / "o")]) == 2
    assert "capture poses SRC" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
