"""`gautoao capture CONFIG --out DIR [--resume [--views FILE]] [-o k=v ...]`: capture a scan into DIR
(``--views``: also the arm poses of a views file from ``gautoao suggest-views``, after the trajectory's).
`gautoao capture poses SRC --out DST [--estimator colmap] [--set k=v ...]`: pose a capture.

DIR is the capture folder itself (images/, depth/, transforms.json, gautoao_capture.json,
capture_summary.json). Only the config's ``capture`` section is used and validated.

``capture poses`` reads a capture whose frames may lack ``transform_matrix`` (no arm poses),
estimates the camera poses with a ``pose_estimator`` plugin and writes a new complete capture at
DST (SRC is never modified; an existing non-empty DST is refused; nothing is left at DST on
failure). The word ``poses`` in the CONFIG position selects this form (argparse cannot mix a
sub-command with the CONFIG positional, so both share one parser).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

from ._common import add_overrides, registry


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("capture", help="capture an in-hand scan (camera + arm) into a capture folder, or pose one",
                       usage="gautoao capture CONFIG --out DIR [--resume [--views FILE]] [-o KEY=VALUE ...]\n"
                             "       gautoao capture poses SRC --out DST [--estimator NAME] [--set KEY=VALUE ...]",
                       description="Move the wrist step by step, grab a frame at each steady pose and record "
                                   "T_W_E, joints and both clocks' timestamps. Safe to interrupt: re-run with --resume. "
                                   "`capture poses SRC --out DST` instead estimates the camera poses of a capture "
                                   "without arm poses from its images (structure from motion, metric scale from "
                                   "depth) and writes a new complete capture at DST; SRC is never modified.")
    p.add_argument("config", help="run config (its capture section: camera, arm, T_W_C_file, trajectory, loop), "
                                  "or the word `poses`")
    p.add_argument("src", nargs="?", type=Path, help="with `poses`: the capture folder to pose (frames may lack "
                                                     "transform_matrix)")
    p.add_argument("--out", type=Path, required=True, help="capture folder to write")
    p.add_argument("--resume", action="store_true", help="continue the capture in --out after its last complete frame")
    p.add_argument("--views", type=Path, metavar="FILE", help="with --resume: also visit the arm poses of this views file "
                   "(from `gautoao suggest-views`) after the trajectory's")
    add_overrides(p)
    g = p.add_argument_group("capture poses")
    g.add_argument("--estimator", default="colmap", help="pose_estimator plugin (see `gautoao plugins`; default colmap)")
    g.add_argument("--set", dest="estimator_options", action="append", default=[], metavar="KEY=VALUE",
                   help="an option of the estimator, e.g. --set matcher=sequential (repeatable; values are YAML)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    if args.config == "poses":
        return _run_poses(args)
    if args.src is not None or args.estimator_options:
        from gautoao_core.errors import ConfigError

        raise ConfigError(f"unexpected argument {args.src or '--set'}: `gautoao capture CONFIG --out DIR` takes one "
                          "config; to estimate poses use `gautoao capture poses SRC --out DST`")
    from gautoao_core.config import load_config, resolve
    from gautoao_core.errors import ConfigError
    from gautoao_core.pipeline import RunContext
    from gautoao_core.stages import capture_stage

    @dataclass
    class _CaptureContext(RunContext):
        out: Path = Path("capture")
        extra_targets: list | None = None  # the --views poses, after the trajectory's

        @property
        def capture_dir(self) -> Path:  # --out is the capture folder itself
            return self.out

    cfg = load_config(args.config, args.override)
    if cfg.capture.input is not None:
        raise ConfigError(f"capture.input is set ({cfg.capture.input}): this config replays an existing capture; "
                          "remove capture.input (or use -o capture.input=null) to capture")
    reg = registry()
    resolve(cfg, reg, stages=["capture"])
    views = None
    if args.views is not None:
        from gautoao_core.query.next_views import load_views

        if not args.resume:
            raise ConfigError("--views adds poses to an existing capture: use it with --resume")
        views = load_views(args.views)
    ctx = _CaptureContext(cfg, reg, args.out.parent, resume=args.resume, out=args.out, extra_targets=views)
    capture_stage(ctx)
    print(f"capture folder: {args.out}")
    return 0


def _run_poses(args: argparse.Namespace) -> int:
    import json

    import numpy as np
    import pydantic

    from gautoao_core.capture import POSE_SOURCE_KEY, read_capture, require_new_output, write_posed_capture
    from gautoao_core.config import apply_overrides
    from gautoao_core.errors import ConfigError
    from gautoao_core.logs import get_logger

    log = get_logger("gautoao.capture")
    if args.src is None:
        raise ConfigError("usage: gautoao capture poses SRC --out DST [--estimator NAME] [--set KEY=VALUE ...]")
    if args.resume or args.override or args.views:
        raise ConfigError("--resume, --views and -o apply to capturing; `capture poses` takes estimator options as --set KEY=VALUE")
    # Same KEY=VALUE (YAML value) rules as -o; here the keys are the estimator's options.
    options = apply_overrides({}, args.estimator_options)
    require_new_output(args.out)  # before the (long) estimation, not after it
    cap = read_capture(args.src, verify="full", require_poses=False)
    reg = registry()
    spec = reg.get("pose_estimator", args.estimator)
    try:
        opts = spec.options.model_validate(options)
    except pydantic.ValidationError as exc:
        raise ConfigError(f"--set: invalid options for pose_estimator '{args.estimator}': {exc}") from None
    estimator = reg.create("pose_estimator", args.estimator, opts)
    log.info(f"poses: {len(cap)} frames from {args.src}; estimator {args.estimator}")
    result = estimator.estimate(cap).validate(len(cap))
    report = result.report
    if report.get("warning"):
        log.warning(report["warning"])
    source = {"estimator": args.estimator, "options": opts.model_dump(mode="json"), "source_capture": str(args.src),
              "source_had_poses": [f.T_E_C is not None for f in cap.frames].count(True), "report": report}
    write_posed_capture(cap, np.nan_to_num(result.T_E_C), result.registered, args.out, json.loads(json.dumps(source)))
    n = int(result.registered.sum())
    scale = report.get("scale_m_per_unit")
    print(f"[capture poses] {n}/{len(cap)} frames posed" + (f", metric scale {scale:.5g} m per SfM unit" if scale else "")
          + f"; report in {args.out / 'transforms.json'} ({POSE_SOURCE_KEY})")
    print(f"capture folder: {args.out}")
    return 0
