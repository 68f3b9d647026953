"""`gautoao eval ...`: evaluations.

* ``gautoao eval [--json]``: part queries on the simulated library (every object, its labels.json
  tasks, three corruption strengths of the simulated models), both query modes: mIoU, localisation
  accuracy and 3D IoU (protocol: docs/evaluation.md). ``gautoao eval CAPTURE...`` evaluates capture
  folders that carry ground-truth labels, on their own tasks. ``--rescore --out DIR`` scores the fits
  an earlier evaluation left in DIR again with the current query options (``-o query....``), without
  preprocessing or fitting.
* ``gautoao eval recon [CAPTURE] [--json] [--every K]``: reconstruction PSNR (masked) and depth
  error on held-out frames (logic in :mod:`gautoao_core.reconstruct.eval_recon`); without CAPTURE
  the demo default is captured first.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from ._common import add_overrides, default_run_dir, registry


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
    p.add_argument("--world", metavar="NAME", help="(queries) the simulated world whose objects are evaluated "
                   "(default: the only one installed; `gautoao plugins` lists them)")
    p.add_argument("--strengths", nargs="+", choices=["ideal", "default", "doubled"],
                   help="(queries) corruption strengths of the simulated models (default: all three)")
    p.add_argument("--quick", action="store_true", help="(queries) a smaller capture and fit, for a first look")
    p.add_argument("--rescore", action="store_true", help="(queries) score the fits of an earlier evaluation in --out "
                   "again with the current query options (no preprocessing or fitting; refused when the fit options differ)")
    p.add_argument("--ray", metavar="ADDRESS", help="(queries) run the objects and strengths as Ray tasks: 'local' "
                   "starts a local cluster, else the cluster at ADDRESS (default: in this process; docs/batch.md)")
    add_overrides(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from gautoao_core.errors import GautoaoError

    if args.targets and args.targets[0] == "recon":
        if len(args.targets) > 2:
            raise GautoaoError("gautoao eval recon takes at most one CAPTURE")
        return _recon(args, Path(args.targets[1]) if len(args.targets) == 2 else None,
                      8 if args.every is None else args.every)
    return _parts(args, 6 if args.every is None else args.every)


def _parts(args: argparse.Namespace, every: int) -> int:
    from gautoao_core.batch.config import base_data
    from gautoao_core.config import apply_overrides
    from gautoao_core.query.eval_runner import QUICK, evaluate_parts

    overrides = (QUICK if args.quick else []) + list(args.override)
    base = apply_overrides(base_data(args.config), overrides)
    if args.rescore and args.out is None:
        from gautoao_core.errors import GautoaoError

        raise GautoaoError("eval --rescore: give --out, the folder of the evaluation whose fits to score again")
    out = (args.out or default_run_dir("eval")).resolve()
    res = evaluate_parts(base, out, captures=[Path(p) for p in args.targets], world=args.world, objects=args.objects,
                         strengths=args.strengths, every=every, ray=args.ray, overrides=overrides,
                         rescore=args.rescore)
    if args.json:
        print(json.dumps(res.json_summary(), indent=2))
    else:
        print(res.table, end="")
        print(f"saved: {', '.join(str(f) for f in res.files)}")
    return 0


def _recon(args: argparse.Namespace, path: Path | None, every: int) -> int:
    """``gautoao eval recon [CAPTURE] [--json] [--every K] [--out DIR] [-o k=v]``."""
    from gautoao_core.config import load_config, resolve
    from gautoao_core.reconstruct.eval_recon import build_demo_capture, evaluate_capture

    reg = registry()
    overrides = list(args.override)
    if path is None:
        out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="gautoao-eval-recon-"))
        capture_dir, cfg = build_demo_capture(out, reg, overrides)
        cfg = load_config(data=None, overrides=[]) if cfg is None else cfg
        work: Path | None = out
    else:
        capture_dir = path
        if (capture_dir / "capture" / "transforms.json").exists():  # a run folder was given
            capture_dir = capture_dir / "capture"
        cfg = load_config(args.config, overrides) if args.config else load_config(None, overrides)
        work = Path(args.out) if args.out else None
    resolve(cfg, reg, stages=["reconstruct"])
    pre_dir = capture_dir.parent / "preprocess"
    pre = pre_dir if (pre_dir / "frames.json").exists() else None
    res = evaluate_capture(capture_dir, cfg.reconstruct, reg, every=every, preprocess_dir=pre,
                           seed=cfg.seed, work_dir=work)
    if args.json:
        print(json.dumps(res))
        return 0
    print(f"held-out frames: {res['n_test']} (every {res['every']}th), fitted on {res['n_train']}, "
          f"{res['n_gaussians']} Gaussians, {res['fit_size'][0]}x{res['fit_size'][1]}, {res['seconds']:.1f} s")
    for f in res["per_frame"]:
        print(f"  {f['name']}: PSNR {f['psnr']:.2f} dB, depth error {f['depth_abs_err_m']} m")
    print(f"PSNR (masked): {res['psnr']:.2f} dB (over the {res['background']} background; bare renders over "
          f"black: {res['psnr_over_black']:.2f} dB)   depth abs error: {res['depth_abs_err_m']} m")
    print("where the error is: " + ", ".join(
        f"{name.replace('_', ' ')} {r['psnr']:.2f} dB ({100 * r['error_share']:.0f} % of it, {r['pixels']} px)"
        for name, r in res["regions"].items()))
    if res["outside_rim"] is not None:
        print(f"just outside the masks (not in the PSNR): {res['outside_rim']['psnr']:.2f} dB over "
              f"{res['outside_rim']['pixels']} px")
    return 0
