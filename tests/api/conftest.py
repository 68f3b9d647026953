"""One tiny simulated run, built by examples/robot_loop.py (dry run), shared by the API tests."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
#: The demo preset cut down to seconds: 12 frames at 96x72, 40 fit steps.
TINY = ["-o", "capture.camera.width=96", "-o", "capture.camera.height=72", "-o", "capture.trajectory.steps=6",
        "-o", "reconstruct.iterations=40", "-o", "query.heatmap_views=1"]


@pytest.fixture(scope="session")
def tiny_overrides() -> list[str]:
    return list(TINY)


@pytest.fixture(scope="session")
def robot_loop_module():
    spec = importlib.util.spec_from_file_location("robot_loop", REPO / "examples" / "robot_loop.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["robot_loop"] = mod  # its dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="session")
def arm_moves():
    """Every joint move a sim arm is sent in this session: (arm, target joints)."""
    from gautoao_plugins.sim.arm import SimArm

    calls: list[tuple[object, object]] = []
    original = SimArm._move_joints

    def record(self, q, speed, acceleration):
        calls.append((self, q.copy()))
        return original(self, q, speed, acceleration)

    mp = pytest.MonkeyPatch()
    mp.setattr(SimArm, "_move_joints", record)
    yield calls
    mp.undo()


@pytest.fixture(scope="session")
def dry_loop(tmp_path_factory, robot_loop_module, arm_moves):
    """(LoopResult, run folder) of the example on the sim world, without --execute."""
    out = tmp_path_factory.mktemp("loop") / "run"
    res = robot_loop_module.robot_loop(robot_loop_module.parse_args(["--out", str(out), "--json", *TINY]))
    return res, out


@pytest.fixture(scope="session")
def built_run(dry_loop) -> Path:
    return dry_loop[1]
