"""Shared fixtures. Progress bars are silenced; nothing here downloads anything."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

os.environ.setdefault("GAUTOAO_NO_PROGRESS", "1")
sys.path.insert(0, str(Path(__file__).parent))

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


@pytest.fixture
def mock_registry():
    """A registry with only the mock plugins, registered the normal way."""
    import mock_plugins

    from gautoao_core.registry import Registry

    reg = Registry()
    reg.register_plugin(mock_plugins, distribution="gautoao-tests")
    return reg


@pytest.fixture
def calibrated_preset(tmp_path):
    """``calibrated_preset(name)``: a copy of ``configs/<name>`` beside a calibration.json, as a lab's
    configs folder is after `gautoao calibrate` (a preset whose capture reads T_W_C_file does not
    validate before that, by design)."""
    import json
    import shutil

    def make(name: str) -> Path:
        dst = tmp_path / "configs"
        dst.mkdir(exist_ok=True)
        shutil.copy(REPO / "configs" / name, dst / name)
        T = [[1.0, 0, 0, 0.5], [0, 1.0, 0, 0], [0, 0, 1.0, 0.4], [0, 0, 0, 1.0]]
        (dst / "calibration.json").write_text(json.dumps({"T_W_C": T}))
        return dst / name

    return make
