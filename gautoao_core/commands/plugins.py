"""`gautoao plugins [--json]`: every installed component, its provider and whether it is usable here,
then what plugins add besides components: evaluation worlds (kind ``world``) and CLI sub-commands
(kind ``command``, named as typed after ``gautoao``)."""

from __future__ import annotations

import argparse
import json

from ..contributions import COMMAND_GROUPS
from ..logs import get_logger
from ._common import registry


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plugins", help="list installed plugins (kind, name, provider, usable here?)")
    p.add_argument("--json", action="store_true", help="print a JSON list of rows")
    p.set_defaults(func=_run)


def core_commands() -> dict[str, set[str]]:
    """group -> the names the core itself uses there (a plugin's command of such a name is skipped)."""
    from ..benchmarks import commands
    from ..cli import build_parser

    return {"": set(build_parser().commands.choices), "bench": {c.name for c in commands()}}  # type: ignore[attr-defined]


def rows(reg, reserved: dict[str, set[str]] | None = None) -> list[dict]:
    reserved = core_commands() if reserved is None else reserved
    out = []
    for spec in reg.specs():
        ok, reason = spec.availability()
        out.append({"kind": spec.kind, "name": spec.name, "distribution": spec.distribution,
                    "summary": spec.summary, "available": ok, "reason": reason})
    for w in reg.worlds():
        out.append({"kind": "world", "name": w.name, "distribution": w.distribution, "summary": w.summary,
                    "available": True, "reason": ""})
    for group in COMMAND_GROUPS:
        for c in reg.commands(group):
            shadowed = c.name in reserved.get(group, set())
            out.append({"kind": "command", "name": f"{group} {c.name}".strip(), "distribution": c.distribution,
                        "summary": c.help, "available": not shadowed,
                        "reason": "skipped: the core has a command of that name" if shadowed else ""})
    return out


def _run(args: argparse.Namespace) -> int:
    reg = registry()
    table = rows(reg)
    if args.json:
        print(json.dumps(table, indent=2))
    else:
        widths = [max([len(r[k]) for r in table] + [len(k)]) for k in ("kind", "name", "distribution")]
        head = ("KIND", "NAME", "PROVIDER")
        print("  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True)) + "  USABLE  SUMMARY")
        for r in table:
            usable = "yes" if r["available"] else "no"
            line = "  ".join(r[k].ljust(w) for k, w in zip(("kind", "name", "distribution"), widths, strict=True))
            print(f"{line}  {usable:<6}  {r['summary']}")
            if not r["available"]:
                print(" " * (sum(widths) + 6) + f"  -> {r['reason']}")
    for f in reg.failures:  # never hidden, never fatal
        get_logger("gautoao.plugins").warning(f"plugin '{f.entry_point}' from distribution '{f.distribution}' "
                                              f"failed to load: {f.error}")
    return 0
