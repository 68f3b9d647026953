"""The realsense camera on recordings made here with pyrealsense2's software_device."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

pytest.importorskip("pyrealsense2")

from rs_recording import record  # noqa: E402

from gautoao_core.errors import FrameTimeoutError, HardwareError  # noqa: E402
from gautoao_core.registry import Registry  # noqa: E402

H, W, N = 30, 40, 6


def _frames(n: int = N):
    rng = np.random.default_rng(7)
    colors = [rng.integers(0, 256, (H, W, 3), dtype=np.uint8) for _ in range(n)]
    depths = [rng.integers(300, 3000, (H, W)).astype(np.uint16) for _ in range(n)]
    return colors, depths


def _near_neighbour(got: np.ndarray, want: np.ndarray) -> bool:
    """Every valid aligned value equals the raw value at the same pixel or one of its 8 neighbours."""
    pad = np.pad(want, 1)
    cands = [pad[1 + dy: 1 + dy + H, 1 + dx: 1 + dx + W] for dy in (-1, 0, 1) for dx in (-1, 0, 1)]
    ok = np.any([np.isclose(got, c, rtol=1e-6) for c in cands], axis=0)
    return bool(np.all(ok | (got == 0)))


def _camera(**opts):
    import gautoao_plugins.realsense as plugin

    reg = Registry()
    reg.register_plugin(plugin)
    return reg.create("camera", "realsense", {"spatial_filter": False, **opts})


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("rs") / "scan.db3"
    colors, depths = _frames()
    info = record(path, colors, depths, depth_units=0.0005, coeffs=(0.0, 0.0, 0.0, 0.0, 0.0))
    return path, colors, depths, info


def test_playback_delivers_every_frame_in_order(recording):
    path, colors, depths, info = recording
    cam = _camera(playback=str(path))
    with cam:
        k = cam.intrinsics()
        assert (k.width, k.height) == (W, H)
        np.testing.assert_allclose([k.fx, k.fy, k.cx, k.cy], [info["fx"], info["fy"], info["cx"], info["cy"]], rtol=1e-6)
        assert cam.depth_scale() == pytest.approx(0.0005)  # from the recording, not the 0.001 default
        assert cam.serial() == "SW-0001"
        for i in range(N):
            f = cam.read(2.0).validate()
            assert np.array_equal(f.rgb, colors[i]), i
            # Identity extrinsics and equal intrinsics: the SDK's aligner maps each depth pixel onto
            # itself, up to its float rounding (a few holes, a few pixels taken from a neighbour).
            want = depths[i].astype(np.float32) * np.float32(0.0005)
            exact = np.isclose(f.depth, want, rtol=1e-6)
            assert exact.mean() > 0.85, (i, exact.mean())
            other = depths[(i + 1) % N].astype(np.float32) * np.float32(0.0005)
            assert np.isclose(f.depth, other, rtol=1e-6).mean() < 0.05  # and it is frame i's depth
            assert _near_neighbour(f.depth, want)
            assert f.timestamp == pytest.approx((info["t0_ms"] + i * info["period_ms"]) / 1000.0)
            np.testing.assert_array_equal(f.K, k.K)
        with pytest.raises(FrameTimeoutError, match="end of recording"):  # repeat is off
            cam.read(1.0)


def test_slow_reader_loses_no_frame(tmp_path):
    import time

    colors, depths = _frames(40)
    path = tmp_path / "long.db3"
    record(path, colors, depths)
    cam = _camera(playback=str(path))
    with cam:
        got = []
        for i in range(40):
            if i in (3, 20):
                time.sleep(0.4)  # the playback waits for us
            got.append(cam.read(2.0).rgb)
    assert all(np.array_equal(g, c) for g, c in zip(got, colors, strict=True))


def test_distortion_and_filters(tmp_path):
    colors, depths = _frames(3)
    for d in depths:
        d[10:14, 10:14] = 0  # holes
    path = tmp_path / "dist.db3"
    record(path, colors, depths, coeffs=(0.1, -0.05, 0.001, 0.002, 0.0))
    cam = _camera(playback=str(path), spatial_filter=True, hole_filling=1)
    with cam:
        np.testing.assert_allclose(cam.intrinsics().distortion, (0.1, -0.05, 0.001, 0.002), rtol=1e-6)
        f = cam.read(2.0)
        assert f.meta["distortion_model"].endswith("brown_conrady")
        assert np.count_nonzero(f.depth[10:14, 10:14] == 0) == 0  # holes filled


def test_missing_recording_and_devices(tmp_path, monkeypatch):
    with pytest.raises(HardwareError, match="does not exist"):
        _camera(playback=str(tmp_path / "none.db3")).connect()
    import gautoao_plugins.realsense.camera as impl

    monkeypatch.setattr(impl, "attached_serials", lambda rs: [])
    with pytest.raises(HardwareError, match="no RealSense camera is attached"):
        _camera().connect()
    monkeypatch.setattr(impl, "attached_serials", lambda rs: ["111", "222"])
    with pytest.raises(HardwareError, match="no camera with serial '333'; attached serials: 111, 222"):
        _camera(serial="333").connect()
    with pytest.raises(HardwareError, match="2 cameras are attached .*set serial"):
        _camera().connect()


def test_capture_from_recording(recording, tmp_path, monkeypatch):
    """`gautoao capture` with the realsense plugin on a recording and the toy arm."""
    import hw_plugins

    from gautoao_core.capture import read_capture, read_png
    from gautoao_core.cli import main
    from gautoao_core.registry import load_registry

    def reg():
        r = load_registry()
        r.register_plugin(hw_plugins, distribution="gautoao-tests")
        return r

    monkeypatch.setattr("gautoao_core.commands.capture.registry", reg)
    path, colors, depths, _ = recording
    T = np.eye(4)
    T[:3, 3] = [0.8, 0.0, 0.3]
    cfg = {"stages": ["capture"], "capture": {
        "camera": {"plugin": "realsense", "playback": str(path), "spatial_filter": False},
        "arm": {"plugin": "toy"}, "T_W_C": T.tolist(),
        "trajectory": {"wrist_start_deg": -50, "wrist_stop_deg": 50, "steps": N, "tilt_joint": None},
        "loop": {"settle_s": 0, "poll_s": 0, "frames_per_pose": 1, "retries": 0}}}
    cfg_path = tmp_path / "c.yaml"
    cfg_path.write_text(yaml.safe_dump(cfg))
    out = tmp_path / "cap"
    assert main(["capture", str(cfg_path), "--out", str(out)]) == 0
    cap = read_capture(out)
    assert len(cap) == N and cap.depth_scale == pytest.approx(0.0005)
    assert cap.sidecar["camera_serial"] == "SW-0001"
    for i in range(N):
        assert np.array_equal(cap.load_rgb(i), colors[i])
        # The depth PNG keeps the device's own unit (0.5 mm here): aligned z16 values, unchanged.
        raw = read_png(cap.frames[i].depth_path, color=False)
        assert raw.dtype == np.uint16 and (raw == depths[i]).mean() > 0.85
