"""Tiny simulated captures for the batch tests (made once per session, in this process)."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from batch_inputs import OBJECTS  # noqa: E402


@pytest.fixture(scope="session")
def captures(tmp_path_factory):
    """Three labelled sim captures (64x48, 8 frames) and one with a corrupt transforms.json."""
    from gautoao_core.batch.config import base_data
    from gautoao_core.config import apply_overrides, load_config
    from gautoao_core.pipeline import run_pipeline
    from gautoao_core.registry import load_registry

    root = tmp_path_factory.mktemp("captures")
    reg = load_registry()
    for obj in OBJECTS:
        data = apply_overrides(base_data(None), ["stages=[capture]", f"capture.camera.object={obj}",
                                                 "capture.camera.width=64", "capture.camera.height=48",
                                                 "capture.trajectory.steps=4"])
        run_pipeline(load_config(data=data), reg, root / f"{obj}-run")
        shutil.move(root / f"{obj}-run" / "capture", root / obj)
    bad = root / "broken"
    shutil.copytree(root / "mug", bad)
    (bad / "transforms.json").write_text("{ not json")
    return {**{o: root / o for o in OBJECTS}, "broken": bad}
