"""Helpers shared by the sub-commands."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..logs import get_logger

if TYPE_CHECKING:
    from ..contributions import CommandSpec

log = get_logger(__name__)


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


class DeferredParser(argparse.ArgumentParser):
    """A parser whose arguments can be added when it is first used (it parses, or prints its help or
    usage) instead of when the CLI is built: :meth:`defer` takes the function that adds them. So
    ``gautoao --help`` loads no plugin and ``gautoao bench --help`` imports no benchmark module."""

    _deferred: Callable[[argparse.ArgumentParser], None] | None = None

    def defer(self, configure: Callable[[argparse.ArgumentParser], None]) -> None:
        self._deferred = configure

    def configure_now(self) -> None:
        configure, self._deferred = self._deferred, None
        if configure is not None:
            configure(self)

    def parse_known_args(self, args: Any = None, namespace: Any = None) -> Any:
        self.configure_now()
        return super().parse_known_args(args, namespace)

    def format_help(self) -> str:
        self.configure_now()
        return super().format_help()

    def format_usage(self) -> str:
        self.configure_now()
        return super().format_usage()


def configure_later(p: argparse.ArgumentParser, configure: Callable[[argparse.ArgumentParser], None]) -> None:
    """``configure(p)`` when ``p`` is first used (a :class:`DeferredParser`), else now."""
    if isinstance(p, DeferredParser):
        p.defer(configure)
    else:
        configure(p)


def add_commands(sub: argparse._SubParsersAction, specs: Iterable[CommandSpec]) -> None:
    """Add one sub-command per :class:`~gautoao_core.contributions.CommandSpec`; its arguments are
    added (``spec.configure``) when it is parsed. A name ``sub`` already has keeps the first one,
    with a warning naming the one skipped."""
    for c in specs:
        if c.name in sub.choices:
            log.warning("'%s' from %s is skipped: the core has a command of that name",
                        c.name, c.distribution or "the core")
            continue
        p = sub.add_parser(c.name, help=c.help, description=c.description or c.help)
        configure_later(p, c.configure)
        p.set_defaults(func=c.run)


def add_plugin_commands(sub: argparse._SubParsersAction, group: str) -> None:
    """Add the sub-commands the installed plugins contribute to ``group`` ("" = top level; see
    :mod:`gautoao_core.contributions`). A name the core already uses keeps the core's command."""
    add_commands(sub, registry().commands(group))
