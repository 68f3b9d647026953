"""`gautoao bench splat`: every usable splatter backend against torch-ref (gautoao_core.splat.benchmark).

N = 10k and 100k Gaussians, 128x128 and 256x256, D = 4 and 16, measured in one run: forward and
forward + backward time, peak memory and the speed-up over ``torch-ref``.
"""

from __future__ import annotations

import argparse
import json
import sys

from ..logs import get_logger

log = get_logger(__name__)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print a JSON list of rows (backend, n, width, height, "
                                                       "channels, fwd_ms, fwd_bwd_ms, peak_mb, ratio_fwd_bwd)")
    p.add_argument("--quick", action="store_true", help="tiny sizes (2k Gaussians, 64x64), one repetition: a smoke run")
    p.add_argument("--backend", action="append", default=None, metavar="NAME",
                   help="only this backend (repeatable); torch-ref always runs for the ratio")


def main(args: argparse.Namespace) -> int:
    """Measure, print the table (or the rows as JSON); exit 1 when a parity check failed."""
    from gautoao_core.splat.benchmark import format_table, run

    def progress(row: dict) -> None:
        log.info("measured %s n=%d %dx%d D=%d", row["backend"], row["n"], row["width"], row["height"], row["channels"])

    rows, info = run(quick=args.quick, backends=args.backend, progress=progress)
    if args.json:
        print(json.dumps(rows, indent=2))
        print(json.dumps(info), file=sys.stderr)
    else:
        print(format_table(rows, info))
    failed = [c for c in info.get("checks", []) if not c["ok"]]
    return 1 if failed else 0
