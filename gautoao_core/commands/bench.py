"""`gautoao bench <NAME>`: benchmarks, one sub-sub-command each.

``bench splat`` is built in. Others plug in in one of three ways:

* a plugin's ``gautoao_commands`` hook returns them (group ``bench``, see
  :func:`gautoao_core.contributions.benchmark`): ``bench models``, ``bench poses`` and
  ``bench sim`` come from the models, colmap and sim plugins;
* ``add_bench_subcommand(name, register_fn)`` (before the CLI parser is built), where
  ``register_fn(subparsers)`` adds its parser with ``set_defaults(func=handler)`` exactly like a
  top-level command (``handler(args) -> int``);
* a module ``gautoao_core/benchmarks/<name>.py`` exposing ``run(json: bool) -> rows`` (and
  optionally ``quick``): it becomes ``gautoao bench <name> [--json] [--quick]`` automatically.
  It may add options with ``add_arguments(parser)``; ``run`` receives every parsed option its
  signature names. Such modules keep their heavy imports inside ``run``: they are imported when
  the parser is built.
"""

from __future__ import annotations

import argparse
import json
import pkgutil
import sys
from collections.abc import Callable

from gautoao_core.benchmarks.e2e import register as register_e2e

from ..contributions import run_benchmark
from ._common import add_plugin_commands

#: name -> register_fn(subparsers). Explicit entries win over auto-discovered benchmark modules.
BENCH_SUBCOMMANDS: dict[str, Callable[[argparse._SubParsersAction], None]] = {}


def add_bench_subcommand(name: str, register_fn: Callable[[argparse._SubParsersAction], None]) -> None:
    """Add ``gautoao bench <name>``; ``register_fn(subparsers)`` creates its parser."""
    BENCH_SUBCOMMANDS[name] = register_fn


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="benchmarks (bench splat, ...)", description=__doc__.split("\n\n")[0])
    bsub = p.add_subparsers(dest="bench", metavar="BENCHMARK", parser_class=type(p))
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])
    for fn in BENCH_SUBCOMMANDS.values():
        fn(bsub)
    for name in _discovered():
        if name not in BENCH_SUBCOMMANDS:
            _register_module(bsub, name)
    add_plugin_commands(bsub, "bench")


def _discovered() -> list[str]:
    try:
        import gautoao_core.benchmarks as pkg
    except ImportError:
        return []
    return sorted(m.name for m in pkgutil.iter_modules(pkg.__path__) if not m.name.startswith("_"))


def _register_module(bsub: argparse._SubParsersAction, name: str) -> None:
    p = bsub.add_parser(name, help=f"benchmark gautoao_core.benchmarks.{name}")
    p.add_argument("--json", action="store_true", help="print the rows as JSON")
    p.add_argument("--quick", action="store_true", help="small sizes (a smoke run), if the benchmark supports it")
    import importlib

    add = getattr(importlib.import_module(f"gautoao_core.benchmarks.{name}"), "add_arguments", None)
    if add is not None:
        add(p)
    p.set_defaults(func=lambda args: _run_module(name, args))


def _run_module(name: str, args: argparse.Namespace) -> int:
    import importlib

    return run_benchmark(importlib.import_module(f"gautoao_core.benchmarks.{name}").run, args)


def _register_splat(bsub: argparse._SubParsersAction) -> None:
    p = bsub.add_parser("splat", help="splatter backends: fwd / fwd+bwd time, peak memory, speed-up over torch-ref",
                        description="Every usable splatter backend at N = 10k and 100k Gaussians, 128x128 and "
                                    "256x256, D = 4 and 16, measured in one run (see gautoao_core.splat.benchmark).")
    p.add_argument("--json", action="store_true", help="print a JSON list of rows (backend, n, width, height, "
                                                       "channels, fwd_ms, fwd_bwd_ms, peak_mb, ratio_fwd_bwd)")
    p.add_argument("--quick", action="store_true", help="tiny sizes (2k Gaussians, 64x64), one repetition: a smoke run")
    p.add_argument("--backend", action="append", default=None, metavar="NAME",
                   help="only this backend (repeatable); torch-ref always runs for the ratio")
    p.set_defaults(func=_run_splat)


def _run_splat(args: argparse.Namespace) -> int:
    from gautoao_core.splat.benchmark import format_table, run

    def progress(row: dict) -> None:
        if not args.json:
            print(f"  measured {row['backend']} n={row['n']} {row['width']}x{row['height']} D={row['channels']}",
                  file=sys.stderr)

    rows, info = run(quick=args.quick, backends=args.backend, progress=progress)
    if args.json:
        print(json.dumps(rows, indent=2))
        print(json.dumps(info), file=sys.stderr)
    else:
        print(format_table(rows, info))
    failed = [c for c in info.get("checks", []) if not c["ok"]]
    return 1 if failed else 0


add_bench_subcommand("splat", _register_splat)
add_bench_subcommand("e2e", register_e2e)  # stdlib-only module: its heavy imports run with the benchmark
