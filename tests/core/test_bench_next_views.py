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
