"""`gautoao bench next_views` turns the joints the configured arm and trajectory name."""

from __future__ import annotations

import pytest
from mock_plugins import MockArm

from gautoao_core.benchmarks.next_views import turned_joints
from gautoao_core.config import load_config
from gautoao_core.errors import GautoaoError


def _cfg(**trajectory):
    return load_config(data={"capture": {"arm": {"plugin": "mock"}, "trajectory": trajectory}})


def test_the_wrist_comes_from_the_arm_and_the_tilt_from_the_trajectory(mock_registry, monkeypatch):
    assert turned_joints(_cfg(), mock_registry, 6) == (5, 4)
    monkeypatch.setattr(MockArm, "wrist_joint", 2)  # an arm that turns the object with another joint
    assert turned_joints(_cfg(tilt_joint=1), mock_registry, 6) == (2, 1)


def test_an_arm_or_trajectory_without_the_joints_is_refused(mock_registry, monkeypatch):
    with pytest.raises(GautoaoError, match="tilt_joint is None; the test views need a tilt joint"):
        turned_joints(_cfg(tilt_joint=None), mock_registry, 6)
    monkeypatch.setattr(MockArm, "wrist_joint", 7)
    with pytest.raises(GautoaoError, match="arm plugin 'mock' gives wrist_joint 7, not one of its 6 joints"):
        turned_joints(_cfg(), mock_registry, 6)


def test_part_pixels_counts_the_labelled_part_and_the_table_shows_it(tmp_path):
    import numpy as np

    from gautoao_core.benchmarks.next_views import part_pixels, table
    from gautoao_core.capture import CaptureWriter
    from gautoao_core.geometry import make_T
    from gautoao_core.truth import GroundTruthInfo
    from gautoao_core.types import ArmState, Frame, Intrinsics

    intr = Intrinsics(16, 12, 20.0, 20.0, 8.0, 6.0)
    w = CaptureWriter(tmp_path / "c", intr, make_T(np.eye(3), [0.4, 0.0, 0.3]), sources={"camera": {"plugin": "mock"}},
                      ground_truth=GroundTruthInfo(object="screwdriver", parts={10: "handle", 12: "tip"},
                                                   synonyms={"tip": ["point"]}))
    for i, tip_px in enumerate((2, 4, 9)):
        lab = np.full((12, 16), 10, np.uint8)
        lab.flat[:tip_px] = 12
        w.write_frame(Frame(np.zeros((12, 16, 3), np.uint8), np.full((12, 16), 0.5, np.float32), intr.K, float(i), "cam",
                            labels=lab), ArmState(make_T(np.eye(3), [0.0, 0.0, 0.5]), np.zeros(6), float(i)))
    assert part_pixels(tmp_path / "c", [0, 1], "point") == 3.0  # a synonym names the same label
    assert part_pixels(tmp_path / "c", [2], "handle") == 12 * 16 - 9
    rows = [{"object": "screwdriver", "seed": 0, "strategy": "before", "frames": 12, "part_px": 3.0, "miou": 1.0,
             "accuracy": 0.0, "confidence": 0.1},
            *({"object": "screwdriver", "seed": 0, "strategy": s, "frames": 18, "miou": m, "accuracy": 0.0, "confidence": 0.2}
              for s, m in (("suggested", 4.0), ("random", 2.0), ("even", 0.0)))]
    assert "| screwdriver | 3 | 1.0 / 0.10 | 4.0 / 0.20 | 2.0 / 0.20 | 0.0 / 0.20 |" in table(rows)
