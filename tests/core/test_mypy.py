"""The core type-checks: mypy on gautoao_core with the project's config (pyproject [tool.mypy])."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import tomllib

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.slow  # a few seconds with a warm .mypy_cache; a first run checks every module (minutes on 2 cores)
def test_mypy_finds_no_error_in_the_core():
    # the repository's own .mypy_cache (git-ignored) keeps later runs incremental
    cmd = [sys.executable, "-m", "mypy", "--cache-dir", str(REPO / ".mypy_cache"), "--no-error-summary",
           "--hide-error-context", "gautoao_core"]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=900)
    errors = [ln for ln in proc.stdout.splitlines() if ": error:" in ln]
    assert proc.returncode == 0 and not errors, "\n".join(errors[:40]) or proc.stdout + proc.stderr


def test_the_config_checks_the_core_without_switching_checks_off():
    cfg = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["mypy"]
    assert cfg["files"] == ["gautoao_core"] and not cfg.get("ignore_missing_imports")
    for override in cfg.get("overrides", []):
        assert not override.get("ignore_errors"), f"errors switched off for {override['module']}"
        assert "gautoao_core" not in str(override["module"]), "the core itself must not be exempted"


def test_both_packages_ship_py_typed():
    data = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    for package, folder in (("gautoao_core", "gautoao_core"), ("gautoao_plugins", "plugins")):
        assert (REPO / folder / "py.typed").is_file() and "py.typed" in data[package], package
