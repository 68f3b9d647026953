"""The ``gautoao`` command line: a thin layer over the library.

Each sub-command lives in ``gautoao_core/commands/<name>.py`` and exposes
``register(subparsers)``, which adds its parser with ``set_defaults(func=handler)``;
``handler(args) -> int`` returns the exit code. Plugins add commands through the hook
``gautoao_commands`` (:mod:`gautoao_core.contributions`). A :class:`GautoaoError` becomes a one-line message
and exit code 2 (``--debug`` shows the traceback).
"""

from __future__ import annotations

import argparse
import importlib
import sys
import traceback
from collections.abc import Sequence
from typing import NoReturn

from .errors import GautoaoError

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


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="gautoao", description="GauTOAO: task-oriented understanding of an in-hand object.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    parser.add_argument("--version", action="version", version=f"gautoao {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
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
