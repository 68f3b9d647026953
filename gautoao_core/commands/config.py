"""`gautoao config validate|show|reference`."""

from __future__ import annotations

import argparse

from ._common import add_overrides, registry


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("config", help="validate or show a run config")
    csub = p.add_subparsers(dest="config_command", metavar="ACTION", required=True)
    v = csub.add_parser("validate", help="check a config (structure and every plugin's options)")
    v.add_argument("config")
    add_overrides(v)
    v.set_defaults(func=_validate)
    s = csub.add_parser("show", help="print the resolved config with every default and its description")
    s.add_argument("config", nargs="?", help="config file (default: all defaults)")
    add_overrides(s)
    s.set_defaults(func=_show)
    r = csub.add_parser("reference", help="print the config reference (Markdown) of all sections and plugins")
    r.set_defaults(func=_reference)


def _load(args: argparse.Namespace):
    from gautoao_core.config import load_config, resolve

    cfg = load_config(args.config, args.override)
    return resolve(cfg, registry())


def _validate(args: argparse.Namespace) -> int:
    cfg = _load(args)
    print(f"{args.config}: valid (stages: {', '.join(cfg.stages)})")
    return 0


def _show(args: argparse.Namespace) -> int:
    from gautoao_core.config import show

    print(show(_load(args)), end="")
    return 0


def _reference(args: argparse.Namespace) -> int:
    from gautoao_core.config import reference_markdown

    print(reference_markdown(registry()), end="")
    return 0
