"""`gautoao capture CONFIG --out DIR [--resume] [-o k=v ...]`: capture a scan into DIR.

DIR is the capture folder itself (images/, depth/, transforms.json, gautoao_capture.json,
capture_summary.json). Only the config's ``capture`` section is used and validated.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

from ._common import add_overrides, registry


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("capture", help="capture an in-hand scan (camera + arm) into a capture folder",
                       description="Move the wrist step by step, grab a frame at each steady pose and record "
                                   "T_W_E, joints and both clocks' timestamps. Safe to interrupt: re-run with --resume.")
    p.add_argument("config", help="run config (its capture section: camera, arm, T_W_C_file, trajectory, loop)")
    p.add_argument("--out", type=Path, required=True, help="capture folder to write")
    p.add_argument("--resume", action="store_true", help="continue the capture in --out after its last complete frame")
    add_overrides(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from gautoao_core.config import load_config, resolve
    from gautoao_core.pipeline import RunContext
    from gautoao_core.stages import capture_stage

    @dataclass
    class _CaptureContext(RunContext):
        out: Path = Path("capture")

        @property
        def capture_dir(self) -> Path:  # --out is the capture folder itself
            return self.out

    cfg = load_config(args.config, args.override)
    if cfg.capture.input is not None:
        from gautoao_core.errors import ConfigError

        raise ConfigError(f"capture.input is set ({cfg.capture.input}): this config replays an existing capture; "
                          "remove capture.input (or use -o capture.input=null) to capture")
    reg = registry()
    resolve(cfg, reg, stages=["capture"])
    ctx = _CaptureContext(cfg, reg, args.out.parent, resume=args.resume, out=args.out)
    capture_stage(ctx)
    print(f"capture folder: {args.out}")
    return 0
