"""Helpers shared by the sub-commands."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def add_overrides(p: argparse.ArgumentParser) -> None:
    p.add_argument("-o", "--override", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value, e.g. -o reconstruct.iterations=200 (repeatable)")


def registry() -> Any:
    from gautoao_core.registry import load_registry

    return load_registry()


def default_run_dir(name: str) -> Path:
    """Create a new folder ``runs/<name>-NNN`` under the current directory (exclusively: two
    commands started together get two folders)."""
    from gautoao_core.folders import new_numbered_dir

    return new_numbered_dir(Path("runs"), name)
