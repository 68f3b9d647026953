"""`gautoao eval ...`: evaluations.

* ``gautoao eval [--json]``: part queries on the simulated library (every object, its labels.json
  tasks, three corruption strengths of the simulated models), both query modes: mIoU, localisation
  accuracy and 3D IoU (protocol: docs/evaluation.md). ``gautoao eval CAPTURE...`` evaluates capture
  folders that carry ground-truth labels, on their own tasks.
* ``gautoao eval recon [CAPTURE] [--json] [--every K]``: reconstruction PSNR (masked) and depth
  error on held-out frames (logic in :mod:`gautoao_core.reconstruct.eval_recon`); without CAPTURE
  the demo default is captured first.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ._common import add_overrides


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("eval", help="evaluate part queries (mIoU, localisation) or, with `eval recon`, reconstruction",
                       description=__doc__.split("\n\n", 1)[1] if __doc__ else None,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("targets", nargs="*", metavar="recon|CAPTURE",
                   help="'recon [CAPTURE]' for the reconstruction evaluation; else capture folders with labels "
                   "(default: the simulated library)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--every", type=int, default=None, help="hold out every k-th frame (default: recon 8, queries 6)")
    p.add_argument("--config", type=Path, help="base config (default: the demo preset)")
    p.add_argument("--out", type=Path, help="output folder (default: a new runs/eval-NNN; recon: a temporary folder)")
    p.add_argument("--objects", nargs="+", metavar="NAME", help="(queries) simulated objects to evaluate (default: all)")
    p.add_argument("--strengths", nargs="+", choices=["ideal", "default", "doubled"],
                   help="(queries) corruption strengths of the simulated models (default: all three)")
    p.add_argument("--quick", action="store_true", help="(queries) a smaller capture and fit, for a first look")
    p.add_argument("--ray", metavar="ADDRESS", help="(queries) run the objects and strengths as Ray tasks: 'local' "
                   "starts a local cluster, else the cluster at ADDRESS (default: in this process; docs/batch.md)")
    add_overrides(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from gautoao_core.errors import GautoaoError

    if args.targets and args.targets[0] == "recon":
        if len(args.targets) > 2:
            raise GautoaoError("gautoao eval recon takes at most one CAPTURE")
        from gautoao_core.reconstruct.eval_recon import main

        args.path = Path(args.targets[1]) if len(args.targets) == 2 else None
        args.every = 8 if args.every is None else args.every
        return main(args)
    from gautoao_core.query.eval_cli import run

    args.captures = args.targets
    args.every = 6 if args.every is None else args.every
    return run(args)
