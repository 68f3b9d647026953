"""`gautoao export RUN --format {inria,splat} [--part NAME] [--out DIR]`: a built scene as files standard viewers open."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export", help="write the scene (or one answer's part) for standard 3DGS viewers",
                       description=__doc__.split(": ", 1)[1])
    p.add_argument("run", type=Path, help="run folder with scene/ from `gautoao run`")
    p.add_argument("--format", choices=["inria", "splat"], default="inria",
                   help="inria: the INRIA gaussian-splatting output folder (SIBR viewer); "
                        "splat: antimatter15's .splat for web viewers (default inria)")
    p.add_argument("--part", help="export only the Gaussians of this answer's part (its part, task or results/ folder name)")
    p.add_argument("--out", type=Path, help="destination folder (default RUN/export/)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from gautoao_core.export import export_run

    for path in export_run(args.run, args.format, args.out, args.part):
        print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)")
    return 0
