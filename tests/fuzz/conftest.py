"""Fixtures of the fuzz suite: the real registry (sim plugins), a tiny valid capture, a run folder.

Built once per session; every example works on a copy in its own temporary folder.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from fuzz_inputs import CAPTURE, cli_exit, preprocess_config  # noqa: E402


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
