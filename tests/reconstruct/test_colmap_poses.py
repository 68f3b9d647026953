"""`gautoao capture poses` with the colmap pose estimator on a rendered capture with known poses.

The stand-in object is a box with a sphere on top, covered in a view-consistent random texture
(value noise of the surface point) so that SIFT finds features; a textured wall, static in W, moves
relative to the object and must be kept out of the SfM by the mask. The true T_E_C are known; the
transform_matrix entries and the sidecar are stripped before the estimator sees the capture.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from gautoao_core.capture import POSE_SOURCE_KEY, SIDECAR, TRANSFORMS, CaptureWriter, read_capture
from gautoao_core.cli import main
from gautoao_core.errors import CaptureError, MissingDependencyError
from gautoao_core.geometry import make_T, rotvec_to_matrix
from gautoao_core.types import ArmState, Frame, Intrinsics

# Not imported here: COLMAP runs in a child process (the estimator's `isolate` option), so pycolmap's
# bundled libraries never enter the test process.
pytestmark = pytest.mark.skipif(importlib.util.find_spec("pycolmap") is None, reason="pycolmap not installed")

W, H, N_FRAMES = 320, 240, 24
SS = 2  # supersampling of the colour (per axis)
BOX_C, BOX_H = np.array([0.0, 0.0, 0.11]), np.array([0.04, 0.03, 0.05])
SPH_C, SPH_R = np.array([0.0, 0.0, 0.185]), 0.028


# ----------------------------------------------------------------------------- the stand-in object
_RNG = np.random.default_rng(12345)
#: Random lattices (values in [0, 1]) sampled trilinearly: a view-consistent texture of the surface point.
_OBJ_LO, _OBJ_CELLS = np.array([-0.07, -0.07, 0.0]), ((0.003, 52), (0.008, 20), (0.04, 6))
_OBJ_GRIDS = [_RNG.random((n, n, 2 * n)) for _, n in _OBJ_CELLS]
_WALL_GRID = _RNG.random((128, 128))


def _sample(grid: np.ndarray, coords: np.ndarray) -> np.ndarray:
    from scipy.ndimage import map_coordinates

    return map_coordinates(grid, coords.T, order=1, mode="grid-wrap")


def _texture(p: np.ndarray) -> np.ndarray:
    """Object colour (N, 3) at surface points (N, 3) in E: high-contrast 3 and 8 mm blotches with a
    slow tint (what SIFT needs), the same from every view."""
    (c0, _), (c1, _), (c2, _) = _OBJ_CELLS
    q = p - _OBJ_LO
    g = 0.6 * _sample(_OBJ_GRIDS[0], q / c0) + 0.4 * _sample(_OBJ_GRIDS[1], q / c1)
    g = 0.5 + 0.5 * np.tanh(8.0 * (g - 0.5))
    tint = 0.6 + 0.4 * np.stack([_sample(_OBJ_GRIDS[2], q / c2 + k * 1.7) for k in range(3)], 1)
    return np.clip(0.05 + 0.9 * g[:, None] * tint, 0, 1)


def _wall_texture(xz: np.ndarray) -> np.ndarray:
    """Grey blotches (8 mm) of the static wall at plane coordinates (N, 2)."""
    g = _sample(_WALL_GRID, xz / 0.008)
    return np.repeat((0.1 + 0.8 * (0.5 + 0.5 * np.tanh(6.0 * (g - 0.5))))[:, None], 3, axis=1)


def _raycast(o: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Ray origin (3,), directions (N, 3) with unit z in the camera: z-depth of the first hit (inf none)."""
    inv = 1.0 / np.where(np.abs(d) < 1e-12, 1e-12, d)
    t1, t2 = (BOX_C - BOX_H - o) * inv, (BOX_C + BOX_H - o) * inv
    tn, tf = np.minimum(t1, t2).max(1), np.maximum(t1, t2).min(1)
    t_box = np.where((tf >= tn) & (tn > 0), tn, np.inf)
    oc = o - SPH_C
    a, b, c = (d * d).sum(1), 2 * d @ oc, oc @ oc - SPH_R ** 2
    disc = b * b - 4 * a * c
    t_sph = np.where(disc > 0, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), np.inf)
    return np.minimum(t_box, np.where(t_sph > 0, t_sph, np.inf))


def _rays(intr: Intrinsics, ss: int) -> np.ndarray:
    v, u = np.mgrid[:intr.height * ss, :intr.width * ss].astype(np.float64)
    u, v = (u + 0.5) / ss - 0.5, (v + 0.5) / ss - 0.5  # pixel (u, v) centred on (u, v)
    return np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], -1).reshape(-1, 3)


def _render(T_E_C: np.ndarray, T_W_C: np.ndarray, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """rgb float (H, W, 3) (SS x SS supersampled), depth float32 (H, W) z metres, mask bool (H, W)."""
    o = T_E_C[:3, 3]
    d_c = _rays(intr, SS)
    d_e = d_c @ T_E_C[:3, :3].T
    t = _raycast(o, d_e)
    hit = np.isfinite(t)
    rgb = np.zeros((len(t), 3))
    rgb[hit] = _texture(o + d_e[hit] * t[hit, None])
    d_w, o_w = d_c[~hit] @ T_W_C[:3, :3].T, T_W_C[:3, 3]
    wall = o_w + d_w * ((0.35 - o_w[1]) / d_w[:, 1])[:, None]  # wall at y = 0.35 m in W, static
    rgb[~hit] = _wall_texture(wall[:, [0, 2]])
    rgb = rgb.reshape(intr.height, SS, intr.width, SS, 3).mean((1, 3))
    t = _raycast(o, _rays(intr, 1) @ T_E_C[:3, :3].T).reshape(intr.height, intr.width)
    hit = np.isfinite(t)  # the wall gives no depth reading (beyond the depth range)
    return rgb, np.where(hit, t, 0.0).astype(np.float32), hit


def _write_capture(root: Path, n: int = N_FRAMES, seed: int = 0) -> tuple[Path, np.ndarray]:
    """A capture of the object turning by 360/n deg per frame (with a tilt); returns (root, true T_E_C)."""
    rng = np.random.default_rng(seed)
    intr = Intrinsics(W, H, 300.0, 300.0, (W - 1) / 2, (H - 1) / 2)
    T_W_C = make_T(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]), [0.0, -0.22, 0.13])
    writer = CaptureWriter(root, intr, T_W_C, labels_info={"object": "textured box"})
    truth = []
    for i in range(n):
        angle, tilt = 2 * np.pi * i / n, 0.3 * np.sin(4 * np.pi * i / n)
        T_W_E = make_T(rotvec_to_matrix([tilt, 0, 0]) @ rotvec_to_matrix([0, 0, angle]), [0, 0, 0])
        T_E_C = np.linalg.inv(T_W_E) @ T_W_C
        rgb, depth, mask = _render(T_E_C, T_W_C, intr)
        img = np.clip(np.round((rgb + rng.normal(0, 0.004, rgb.shape)) * 255), 0, 255).astype(np.uint8)
        labels = np.where(mask, 10, 0).astype(np.uint8)
        writer.write_frame(Frame(rgb=img, depth=depth, K=intr.K, timestamp=float(i), labels=labels),
                           ArmState(T_W_E=T_W_E, joints=np.zeros(6), timestamp=float(i)), mask=mask)
        truth.append(T_E_C)
    return root, np.stack(truth)


def _strip_poses(root: Path, keep_frames: list[int] | None = None) -> None:
    """Make ``root`` a capture without arm data: no transform_matrix, no sidecar."""
    tf = json.loads((root / TRANSFORMS).read_text())
    frames = tf["frames"] if keep_frames is None else [tf["frames"][i] for i in keep_frames]
    for f in frames:
        f.pop("transform_matrix")
    tf["frames"] = frames
    (root / TRANSFORMS).write_text(json.dumps(tf, indent=1))
    (root / SIDECAR).unlink()


def _digest(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def _similarity(src: np.ndarray, dst: np.ndarray, with_scale: bool) -> tuple[float, np.ndarray, np.ndarray]:
    """Umeyama: (s, R, t) minimising |s R src + t - dst|^2 over (N, 3) points."""
    mu_s, mu_d = src.mean(0), dst.mean(0)
    S, D = src - mu_s, dst - mu_d
    U, sig, Vt = np.linalg.svd(D.T @ S / len(src))
    E = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    R = U @ E @ Vt
    s = float((sig * np.diag(E)).sum() / ((S ** 2).sum() / len(src))) if with_scale else 1.0
    return s, R, mu_d - s * R @ mu_s


def _rotation_errors_deg(R_align: np.ndarray, T_est: np.ndarray, T_true: np.ndarray) -> np.ndarray:
    rel = np.einsum("ij,njk->nik", R_align, T_est[:, :3, :3])
    cos = (np.einsum("nij,nij->n", rel, T_true[:, :3, :3]) - 1) / 2  # trace(rel^T true)
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def posable(tmp_path_factory) -> tuple[Path, np.ndarray]:
    """(capture folder without poses, true T_E_C (N, 4, 4))."""
    root, truth = _write_capture(tmp_path_factory.mktemp("colmap") / "src")
    _strip_poses(root)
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
    c_est, c_true = T[:, :3, 3], truth[:, :3, 3]
    dist = np.linalg.norm(c_true - BOX_C, axis=1).mean()  # camera-to-object distance, ~0.22 m

    # Similarity alignment (the SfM frame is not E): shape of the trajectory and orientations.
    s, R, t = _similarity(c_est, c_true, with_scale=True)
    err = np.linalg.norm(s * c_est @ R.T + t - c_true, axis=1)
    rot = _rotation_errors_deg(R, T, truth)
    print(f"colmap poses: centre error max {err.max() * 1000:.2f} mm, mean {err.mean() * 1000:.2f} mm; rotation "
          f"max {rot.max():.3f} deg; similarity scale {s:.4f}; {seconds:.1f} s")
    assert err.max() < 0.01 * dist, f"camera-centre error {err.max() * 1000:.2f} mm"
    assert rot.max() < 1.0
    # Metric scale comes from the depth maps, not from the alignment: its scale must be ~1 and a
    # rigid (scale-free) alignment must be as good.
    assert abs(s - 1.0) < 0.02, f"scale off by {100 * (s - 1):.2f}%"
    _, R1, t1 = _similarity(c_est, c_true, with_scale=False)
    err1 = np.linalg.norm(c_est @ R1.T + t1 - c_true, axis=1)
    assert err1.max() < 0.01 * dist, f"rigid camera-centre error {err1.max() * 1000:.2f} mm"

    src = json.loads((dst / TRANSFORMS).read_text())[POSE_SOURCE_KEY]
    assert src["estimator"] == "colmap" and src["report"]["registered"] == N_FRAMES
    assert src["report"]["mask_source"] == "masks"
    assert "NOT the end-effector frame" in src["report"]["frame"]
    assert not (dst / SIDECAR).exists()
    assert seconds < 60  # generous: the run takes ~8 s on 2 cores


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
                      preprocess_dir=None, log=lambda _m: None)
    assert len(res.model) > 100 and (dst.parent / "scene" / "point_cloud.ply").exists()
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
    assert "did not register" in capsys.readouterr().out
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
