"""`gautoao check PATH`: validate a capture folder or a run folder without running anything.

Lists every problem found, each with its fix, and exits 2; with none it prints a short summary and
exits 0. Run it after copying a capture from the robot PC, or before sharing a run folder.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ._common import registry


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("check", help="validate a capture or run folder (lists every problem and its fix)",
                       description="Check a capture folder (transforms.json, sidecar, labels, every image decoded) "
                                   "or a run folder (config.yaml, run.json, its capture, scene and result files) "
                                   "without running anything. Exit 0 when it is sound, 2 with the list of problems.")
    p.add_argument("path", type=Path, help="capture folder or run folder")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from gautoao_core.checks import check_path

    report = check_path(args.path, registry())
    for line in report.summary:
        print(line)
    if report.ok:
        print(f"ok: {args.path} is a sound {report.kind} folder")
        return 0
    n = len(report.problems)
    print(f"{args.path}: {n} problem{'s' if n > 1 else ''}", file=sys.stderr)
    for i, p in enumerate(report.problems, 1):
        print(f"  {i}. {p.what}", file=sys.stderr)
        if p.fix:
            print(f"     fix: {p.fix}", file=sys.stderr)
    return 2
