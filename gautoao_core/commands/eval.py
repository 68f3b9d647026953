"""`gautoao eval ...`: evaluations.

* ``gautoao eval recon [CAPTURE] [--json] [--every K]``: reconstruction PSNR (masked) and depth
  error on held-out frames (logic in :mod:`gautoao_core.reconstruct.eval_recon`); without CAPTURE
  the demo default is captured first.
* ``gautoao eval [RUN]``: part-query evaluation (mIoU, localisation) - the lead's; its handler
  goes in :func:`_run_queries`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ._common import add_overrides

#: First positionals that select an evaluation; anything else is a RUN folder for the query eval.
TARGETS = ("recon",)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("eval", help="evaluate: `eval recon [CAPTURE]` = held-out reconstruction PSNR / depth error",
                       description=__doc__.split("\n\n", 1)[1] if __doc__ else None,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("target", nargs="?", metavar="recon|RUN",
                   help="'recon' for the reconstruction evaluation, else the run folder of a query evaluation")
    p.add_argument("path", nargs="?", type=Path, metavar="CAPTURE",
                   help="(recon) capture folder or run folder; default: build the demo capture first")
    p.add_argument("--json", action="store_true", help="print one JSON object (recon: psnr, depth_abs_err_m, ...)")
    p.add_argument("--every", type=int, default=8, help="(recon) hold out every k-th used frame (default 8)")
    p.add_argument("--config", type=Path, help="(recon) config whose reconstruct section to use (default: built-in "
                   "defaults; the demo preset when the demo capture is built)")
    p.add_argument("--out", type=Path, help="(recon) folder for the demo capture and the fit checkpoint "
                   "(default: a new temporary folder)")
    add_overrides(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    if args.target == "recon":
        from gautoao_core.reconstruct.eval_recon import main

        return main(args)
    return _run_queries(args)


def _run_queries(args: argparse.Namespace) -> int:
    from gautoao_core.errors import GautoaoError

    raise GautoaoError("'gautoao eval' of part queries is not implemented yet; `gautoao eval recon` evaluates "
                       "reconstruction")
