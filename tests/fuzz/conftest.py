"""Fixtures of the fuzz suite: the real registry (sim plugins), a tiny valid capture, a run folder.

Built once per session; every example works on a copy in its own temporary folder.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from fuzz_inputs import cli_exit  # noqa: E402

#: 3 frames of 32x24 from the simulated bouquet: preprocess takes well under a second.
CAPTURE = {
    "camera": {"plugin": "sim", "world": "demo", "object": "sunflowers", "width": 32, "height": 24},
    "arm": {"plugin": "sim", "world": "demo"},
    "trajectory": {"wrist_start_deg": -40.0, "wrist_stop_deg": 40.0, "steps": 3, "tilt_joint": None},
    "loop": {"settle_s": 0.0, "poll_s": 0.0, "frames_per_pose": 1},
}
PREPROCESS = {"segmenter": {"plugin": "sim-sam"}, "clip": {"plugin": "sim-clip"}, "dino": {"plugin": "sim-dino"}}


def preprocess_config(capture_dir: Path) -> dict[str, Any]:
    """A config that preprocesses ``capture_dir`` (the fastest stage that reads every frame)."""
    return {"name": "fuzz", "stages": ["preprocess"], "capture": {"input": str(capture_dir)},
            "preprocess": PREPROCESS}


@pytest.fixture(scope="session", autouse=True)
def _one_registry():
    """Load the plugins once; every in-process CLI call gets the same registry."""
    from gautoao_core.registry import load_registry

    reg = load_registry()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr("gautoao_core.registry.load_registry", lambda autoload=None: reg)
        yield reg


@pytest.fixture(scope="session")
def base_capture(tmp_path_factory) -> Path:
    import yaml

    root = tmp_path_factory.mktemp("fuzz-base")
    cfg = root / "capture.yaml"
    cfg.write_text(yaml.safe_dump({"name": "fuzz", "stages": ["capture"], "capture": CAPTURE}))
    rc, err = cli_exit(["capture", str(cfg), "--out", str(root / "capture")])
    assert rc == 0, err
    return root / "capture"


@pytest.fixture(scope="session")
def base_run(tmp_path_factory, base_capture) -> Path:
    """A run folder with config.yaml, run.json and preprocess/ of ``base_capture``."""
    import yaml

    root = tmp_path_factory.mktemp("fuzz-run")
    cfg = root / "run.yaml"
    cfg.write_text(yaml.safe_dump(preprocess_config(base_capture)))
    rc, err = cli_exit(["run", str(cfg), "--out", str(root / "run")])
    assert rc == 0, err
    return root / "run"
