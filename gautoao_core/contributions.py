"""What a plugin contributes besides components: CLI sub-commands and evaluation worlds.

Plugins return these from the hooks ``gautoao_commands`` and ``gautoao_worlds``
(:mod:`gautoao_core.hookspec`); the registry collects them, the CLI and ``gautoao eval`` use them.
The core names no plugin: what is simulated, exported or benchmarked comes from here.
"""

from __future__ import annotations

import argparse
import inspect
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .truth import GroundTruthInfo

#: The core commands a plugin may add sub-commands to ("" = a new top-level command).
COMMAND_GROUPS: tuple[str, ...] = ("", "bench", "export-onnx")


@dataclass(frozen=True)
class CommandSpec:
    """One CLI sub-command: ``gautoao [GROUP] NAME``.

    group: one of :data:`COMMAND_GROUPS`. name: the sub-command (letters, digits, ``-``).
    configure: ``configure(parser)`` adds its arguments (cheap: no heavy imports).
    run: ``run(args) -> int``, the exit code; it imports heavy packages itself and raises a
    :class:`~gautoao_core.errors.GautoaoError` for bad input (exit 2).
    """

    group: str
    name: str
    help: str
    configure: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    description: str | None = None
    #: Filled by the registry: the distribution that contributed it.
    distribution: str = ""


def command(group: str, name: str, help: str, configure: Callable[[argparse.ArgumentParser], None] | str,
            run: Callable[[argparse.Namespace], int] | str, description: str | None = None) -> CommandSpec:
    """A :class:`CommandSpec` whose ``configure`` and ``run`` may be ``"package.module:function"``:
    the module is imported when the sub-command is parsed (``configure``) or run, never when the
    CLI is built, so ``gautoao --help`` and ``gautoao GROUP --help`` import none of them."""
    from .registry import lazy

    return CommandSpec(group, name, help, lazy(configure) if isinstance(configure, str) else configure,
                       lazy(run) if isinstance(run, str) else run, description)


def benchmark(name: str, help: str, run: Callable[..., Any] | str, description: str | None = None,
              add_arguments: Callable[[argparse.ArgumentParser], None] | str | None = None) -> CommandSpec:
    """``gautoao bench NAME [--json] [--quick] [options]`` around ``run(json: bool[, quick: bool, ...]) -> rows``.

    ``help`` says what the benchmark measures (``gautoao bench --help`` lists it). ``run`` prints
    its own table unless ``json``; with ``--json`` the CLI prints the rows it returns.
    ``run`` and ``add_arguments(parser)`` (the benchmark's own options) may be
    ``"package.module:function"``: imported only when this benchmark is parsed or run.
    ``run`` receives every parsed option its signature names.
    """

    def configure(p: argparse.ArgumentParser) -> None:
        p.add_argument("--json", action="store_true", help="print the rows as JSON")
        p.add_argument("--quick", action="store_true", help="small sizes (a smoke run), if the benchmark supports it")
        if add_arguments is not None:
            from .registry import import_target

            (import_target(add_arguments) if isinstance(add_arguments, str) else add_arguments)(p)

    return CommandSpec("bench", name, help, configure, lambda args: run_benchmark(run, args), description)


def run_benchmark(run: Callable[..., Any] | str, args: argparse.Namespace) -> int:
    """Call a benchmark's ``run`` with the flags it accepts; print its rows with ``--json``."""
    from .registry import import_target

    fn = import_target(run) if isinstance(run, str) else run
    kwargs = {k: getattr(args, k) for k in inspect.signature(fn).parameters if k != "func" and hasattr(args, k)}
    rows = fn(**kwargs)
    if args.json and rows is not None:
        print(json.dumps(rows, indent=2))
    return 0


@dataclass(frozen=True)
class WorldSpec:
    """A simulated world ``gautoao eval`` can capture objects in and whose models it can corrupt.

    objects: ``objects() -> names`` of the objects it can hold (read when the evaluation starts).
    capture_overrides: ``capture_overrides(object) -> ["key=value", ...]``, the config overrides that
    make the capture stage record that object.
    with_strength: ``with_strength(config_data, strength) -> config_data``, a copy whose
    preprocess models run with their corruption scaled by ``strength`` (0 ideal, 1 the defaults);
    it raises a GautoaoError when the configured models are not this world's.
    object_info: ``object_info(object) -> GroundTruthInfo`` (description, parts, tasks: what the
    object's labels.json would hold) without capturing it; None when the world cannot say (queries
    about other objects need it).
    """

    name: str
    objects: Callable[[], Sequence[str]]
    capture_overrides: Callable[[str], list[str]]
    with_strength: Callable[[dict[str, Any], float], dict[str, Any]]
    summary: str = ""
    object_info: Callable[[str], GroundTruthInfo] | None = None
    distribution: str = ""
