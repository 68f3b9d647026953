"""`gautoao calibrate CONFIG [--out calibration.json] [...]`: eye-to-hand calibration of the static camera.

Uses the config's ``capture.camera``, ``capture.arm`` and ``capture.loop`` (speed caps, settling).
The gripper holds a ChArUco board in view of the camera; the arm visits wrist offsets around its
current pose. T_W_C is written to --out only when the residuals are under the thresholds; a report
(``<out>.report.json``) with every view and residual is written either way.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ._common import add_overrides, registry


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="eye-to-hand calibration (ChArUco board in the gripper) -> calibration.json",
                       description="Visit wrist poses, detect the ChArUco board held by the gripper, solve T_W_C with "
                                   "OpenCV's hand-eye solver (static camera), save it if the residuals are small.")
    p.add_argument("config", help="run config: its capture.camera, capture.arm and capture.loop are used")
    p.add_argument("--out", type=Path, default=Path("calibration.json"), help="calibration file to write")
    p.add_argument("--options", type=Path, help="YAML file of calibration options (board, offsets_deg, thresholds)")
    p.add_argument("--squares", help="board squares as XxY, e.g. 7x5")
    p.add_argument("--square-mm", type=float, help="printed square side, mm")
    p.add_argument("--marker-mm", type=float, help="printed marker side, mm")
    p.add_argument("--dictionary", help="ArUco dictionary, e.g. DICT_5X5_100")
    p.add_argument("--method", choices=["tsai", "park", "horaud", "andreff", "daniilidis"], help="hand-eye method")
    p.add_argument("--max-rotation-deg", type=float, help="largest accepted RMS rotation residual, degrees")
    p.add_argument("--max-translation-mm", type=float, help="largest accepted RMS translation residual, mm")
    p.add_argument("--images", type=Path, help="also save every calibration image into this folder")
    add_overrides(p)
    p.set_defaults(func=_run)


def _options(args: argparse.Namespace):
    import yaml
    from pydantic import ValidationError

    from gautoao_core.calibration import CalibrationOptions
    from gautoao_core.errors import ConfigError

    data: dict = {}
    if args.options is not None:
        try:
            data = yaml.safe_load(args.options.read_text()) or {}
        except (OSError, yaml.YAMLError) as exc:
            raise ConfigError(f"--options {args.options}: cannot read ({exc})") from None
    board = data.setdefault("board", {})
    if args.squares:
        try:
            sx, sy = (int(v) for v in args.squares.lower().split("x"))
        except ValueError:
            raise ConfigError(f"--squares {args.squares!r}: expected XxY, e.g. 7x5") from None
        board.update(squares_x=sx, squares_y=sy)
    if args.square_mm is not None:
        board["square_m"] = args.square_mm / 1000.0
    if args.marker_mm is not None:
        board["marker_m"] = args.marker_mm / 1000.0
    if args.dictionary:
        board["dictionary"] = args.dictionary
    for key, value in (("method", args.method), ("max_rotation_deg", args.max_rotation_deg),
                       ("max_translation_mm", args.max_translation_mm)):
        if value is not None:
            data[key] = value
    try:
        return CalibrationOptions.model_validate(data)
    except ValidationError as exc:
        lines = [f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors()]
        raise ConfigError("invalid calibration options:\n  " + "\n  ".join(lines)) from None


def _run(args: argparse.Namespace) -> int:
    from gautoao_core.calibration import CalibrationError, run_calibration, save_calibration
    from gautoao_core.capture import atomic_write_json
    from gautoao_core.config import load_config, resolve

    opts = _options(args)
    cfg = load_config(args.config, args.override)
    reg = registry()
    resolve(cfg, reg, stages=["capture"])
    camera = cfg.capture.camera.create(reg)
    arm = cfg.capture.arm.create(reg)
    dry_run = bool(cfg.capture.arm.describe().get("dry_run", False))
    with camera, arm:
        run = run_calibration(camera, arm, opts, cfg.capture.loop, images_dir=args.images, dry_run=dry_run)
        serial = camera.serial()
    res = run.result
    if res is None:  # dry run: the motions were printed, nothing to solve
        for m in run.messages:
            print(m)
        return 0
    report = args.out.with_suffix(".report.json")
    atomic_write_json(report, {
        "accepted": run.accepted, "method": res.method, "candidate_T_W_C": res.T_W_C.tolist(),
        "rotation_rms_deg": res.rot_rms_deg, "translation_rms_mm": res.trans_rms_mm,
        "thresholds": {"rotation_deg": opts.max_rotation_deg, "translation_mm": opts.max_translation_mm},
        "views": run.views, "messages": run.messages})
    for m in run.messages:
        print(m)
    n = sum(v["detected"] for v in run.views)
    print(f"calibration: {n} of {len(run.views)} views used, method {res.method}")
    print(f"residuals: rotation RMS {res.rot_rms_deg:.3f} deg (max {res.rot_res_deg.max():.3f}), "
          f"translation RMS {res.trans_rms_mm:.2f} mm (max {res.trans_res_mm.max():.2f})")
    if not run.accepted:
        raise CalibrationError(
            f"residuals over the thresholds ({opts.max_rotation_deg} deg, {opts.max_translation_mm} mm); "
            f"{args.out} was not written (details in {report}). Check the board measurements, hold it rigidly, "
            "add more varied poses, or raise --max-rotation-deg / --max-translation-mm")
    save_calibration(args.out, res, views=n, board=opts.board, camera_serial=serial,
                     extra={"report": report.name})
    print(f"saved T_W_C to {args.out}; use it in a config:\n  capture:\n    T_W_C_file: {args.out}")
    return 0
