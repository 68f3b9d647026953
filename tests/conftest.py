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
