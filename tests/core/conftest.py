"""Fixtures of the core tests: a capture-only config on the mock plugins and a CLI that uses them."""

from __future__ import annotations

from pathlib import Path

import pytest

#: Two frames of 16x12 from the mock camera: a run of it takes milliseconds.
CAPTURE_CFG = """
name: folders
stages: [capture]
capture:
  camera: {plugin: mock, width: 16, height: 12}
  arm: {plugin: mock}
  trajectory: {steps: 2, tilt_joint: null}
  loop: {settle_s: 0, poll_s: 0, frames_per_pose: 1}
"""


@pytest.fixture
def cli(monkeypatch, mock_registry):
    """``gautoao_core.cli.main`` with the mock registry (patched where every command loads it)."""
    from gautoao_core.cli import main

    monkeypatch.setattr("gautoao_core.registry.load_registry", lambda autoload=None: mock_registry)
    return main


@pytest.fixture
def cfg(tmp_path) -> Path:
    """CAPTURE_CFG written to a file."""
    p = tmp_path / "c.yaml"
    p.write_text(CAPTURE_CFG)
    return p
