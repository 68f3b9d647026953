"""Helpers shared by the sub-commands."""

from __future__ import annotations

import argparse
import sys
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


def add_plugin_commands(sub: argparse._SubParsersAction, group: str) -> None:
    """Add the sub-commands the installed plugins contribute to ``group`` ("" = top level; see
    :mod:`gautoao_core.contributions`). A name the core already uses keeps the core's command."""
    for c in registry().commands(group):
        if c.name in sub.choices:
            print(f"gautoao: warning: '{c.name}' from {c.distribution} is skipped: the core has a command of that name",
                  file=sys.stderr)
            continue
        p = sub.add_parser(c.name, help=c.help, description=c.description or c.help)
        c.configure(p)
        p.set_defaults(func=c.run)
