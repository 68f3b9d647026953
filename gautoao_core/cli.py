"""The ``gautoao`` command line: a thin layer over the library.

Each sub-command lives in ``gautoao_core/commands/<name>.py`` and exposes
``register(subparsers)``, which adds its parser with ``set_defaults(func=handler)``;
``handler(args) -> int`` returns the exit code. Plugins add commands through the hook
``gautoao_commands`` (:mod:`gautoao_core.contributions`). A :class:`GautoaoError` becomes a one-line message
and exit code 2 (``--debug`` shows the traceback). Progress and diagnostics are ``gautoao`` log lines on
stderr (:mod:`gautoao_core.logs`; ``-v`` adds debug lines, ``-q`` keeps warnings and errors only, and
hides the progress bars); what a command exists to print goes to stdout.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import traceback
from collections.abc import Sequence
from typing import Any, NoReturn

from .errors import GautoaoError
from .logs import cli_logging

#: Sub-command modules, in ``--help`` order.
COMMAND_MODULES = (
    "plugins",
    "config",
    "run",
    "demo",
    "capture",
    "check",
    "calibrate",
    "query",
    "view",
    "eval",
    "confidence",
    "suggest_views",
    "batch",
    "bench",
    "export",
    "export_onnx",
)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # argparse exits 2 already; keep its usage line
        self.print_usage(sys.stderr)
        self.exit(2, f"gautoao: error: {message}\n")


def _add_verbosity(parser: argparse.ArgumentParser, default: object) -> None:
    group = parser.add_mutually_exclusive_group()
    group.add_argument("-v", "--verbose", dest="verbosity", action="store_const", const=1, default=default,
                       help="also show debug lines")
    group.add_argument("-q", "--quiet", dest="verbosity", action="store_const", const=-1, default=default,
                       help="show only warnings and errors (no progress lines or bars)")


class _SubParser(_Parser):
    """A sub-command's parser: takes ``-v`` / ``-q`` after the command too (``gautoao run CONFIG -q``)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        _add_verbosity(self, argparse.SUPPRESS)  # SUPPRESS: absent here, the top-level value stands


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="gautoao", description="GauTOAO: task-oriented understanding of an in-hand object.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    _add_verbosity(parser, 0)
    parser.add_argument("--version", action="version", version=f"gautoao {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_SubParser)
    for name in COMMAND_MODULES:
        importlib.import_module(f"gautoao_core.commands.{name}").register(sub)
    from .commands._common import add_plugin_commands

    add_plugin_commands(sub, "")  # top-level commands of plugins (hook gautoao_commands)
    return parser


def _version() -> str:
    from . import __version__

    return __version__


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        with cli_logging(args.verbosity):
            return int(args.func(args) or 0)
    except GautoaoError as exc:
        if args.debug:
            traceback.print_exc()
        print(f"gautoao: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("gautoao: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
