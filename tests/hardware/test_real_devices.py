"""Checks against the real rig; skipped unless the devices are there. Nothing here moves the arm.

Run on the rig with ``GAUTOAO_UR_HOST=192.168.1.10 pytest -m hardware tests/hardware``.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from log_capture import log_lines

from gautoao_core.registry import load_registry

pytestmark = pytest.mark.hardware


def _realsense_serials() -> list[str]:
    try:
        import pyrealsense2 as rs
    except ImportError:
        return []
    from gautoao_plugins.realsense.camera import attached_serials

    return attached_serials(rs)


@pytest.mark.skipif(not _realsense_serials(), reason="no RealSense camera attached")
def test_realsense_streams_aligned_frames():
    cam = load_registry().create("camera", "realsense", {"warmup_frames": 5})
    with cam:
        k = cam.intrinsics()
        f = cam.read(5.0).validate()
        assert f.rgb.shape == (k.height, k.width, 3)
        assert np.isfinite(f.depth).all() and (f.depth > 0).mean() > 0.2
        assert f.meta["t_host"] > 0 and cam.serial() in _realsense_serials()


@pytest.mark.skipif(not os.environ.get("GAUTOAO_UR_HOST"), reason="set GAUTOAO_UR_HOST to the robot's IP")
def test_ur_state_and_dry_run():
    arm = load_registry().create("arm", "ur_rtde", {"host": os.environ["GAUTOAO_UR_HOST"], "dry_run": True,
                                                    "model": os.environ.get("GAUTOAO_UR_MODEL", "ur3")})
    with arm, log_lines() as logs:
        s = arm.state()
        assert s.joints.shape == (6,) and abs(np.linalg.det(s.T_W_E[:3, :3]) - 1) < 1e-6
        arm.move_wrist(s.joints[5] + 0.1)  # dry run: logged, not moved
        assert np.abs(arm.state().joints - s.joints).max() < 1e-3
    assert any(m.startswith("dry run: moveJ") for m in logs)
