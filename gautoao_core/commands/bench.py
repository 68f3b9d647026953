"""`gautoao bench <NAME>`: benchmarks, one sub-sub-command each.

Every benchmark is a :class:`~gautoao_core.contributions.CommandSpec` of group ``bench``, usually
made with :func:`gautoao_core.contributions.benchmark`: the core's come from
:func:`gautoao_core.benchmarks.commands`, a plugin's from its ``gautoao_commands`` hook
(``bench models``, ``bench poses`` and ``bench sim`` from the models, colmap and sim plugins).
The list is built when ``bench`` is used, and a benchmark's module is imported only when that
benchmark is parsed or run.
"""

from __future__ import annotations

import argparse

from ._common import add_commands, add_plugin_commands, configure_later


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="benchmarks (gautoao bench --help lists what each measures)",
                       description=__doc__.split("\n\n")[0])
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])
    configure_later(p, _add_benchmarks)


def _add_benchmarks(p: argparse.ArgumentParser) -> None:
    from ..benchmarks import commands

    bsub = p.add_subparsers(dest="bench", metavar="BENCHMARK", parser_class=type(p))
    add_commands(bsub, commands())
    add_plugin_commands(bsub, "bench")
