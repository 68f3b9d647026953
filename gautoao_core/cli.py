"""The ``gautoao`` command line: a thin layer over the library.

Each sub-command lives in ``gautoao_core/commands/<name>.py`` and exposes
``register(subparsers)``, which adds its parser with ``set_defaults(func=handler)``;
``handler(args) -> int`` returns the exit code. Plugins add commands through the hook
``gautoao_commands`` (:mod:`gautoao_core.contributions`); the registry is loaded only for a
command the core lacks (a plugin's) or a group that lists plugins' (``bench``, ``export-onnx``),
so ``gautoao --help`` and the core commands start without it. A :class:`GautoaoError` becomes a
one-line message and exit code 2 (``--debug`` shows the traceback). Progress and diagnostics are ``gautoao``
log lines on stderr (:mod:`gautoao_core.logs`; ``-v`` adds debug lines, ``-q`` keeps warnings and errors only,
and hides the progress bars); what a command exists to print goes to stdout.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import traceback
from collections.abc import Sequence
from typing import Any, NoReturn

from .commands._common import DeferredParser, add_plugin_commands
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
    "kernels",
)


class _Parser(DeferredParser):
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


class _TopParser(_Parser):
    """Adds the plugins' top-level commands when the command named is not the core's."""

    commands: argparse._SubParsersAction

    def parse_known_args(self, args: Sequence[str] | None = None, namespace: object = None) -> tuple[argparse.Namespace, list[str]]:  # type: ignore[override]
        argv = list(sys.argv[1:] if args is None else args)
        named = next((a for a in argv if not a.startswith("-")), None)
        if named is not None and named not in self.commands.choices:
            add_plugin_commands(self.commands, "")  # hook gautoao_commands, group ""
        return super().parse_known_args(argv, namespace)


def build_parser() -> argparse.ArgumentParser:
    parser = _TopParser(prog="gautoao", description="GauTOAO: task-oriented understanding of an in-hand object.",
                        epilog="Plugins may add commands: `gautoao plugins` lists them (kind command).")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    _add_verbosity(parser, 0)
    parser.add_argument("--version", action="version", version=f"gautoao {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_SubParser)
    for name in COMMAND_MODULES:
        importlib.import_module(f"gautoao_core.commands.{name}").register(sub)
    parser.commands = sub
    return parser


def _version() -> str:
    from . import __version__

    return __version__


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    with cli_logging(0):  # what parsing warns about (a plugin command skipped) shows at every verbosity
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
