"""`gautoao run CONFIG [--out DIR] [-o k=v ...]`: run the config's stages into a run folder."""

from __future__ import annotations

import argparse
from pathlib import Path

from ._common import add_overrides, default_run_dir, registry


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run a config's stages (capture -> preprocess -> reconstruct -> query)")
    p.add_argument("config")
    p.add_argument("--out", type=Path, help="run folder (default: runs/<name>-NNN)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run in --out")
    add_overrides(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from gautoao_core.config import load_config, resolve
    from gautoao_core.pipeline import run_pipeline

    cfg = load_config(args.config, args.override)
    reg = registry()
    resolve(cfg, reg)  # a config that cannot run leaves no empty default run folder behind
    out = args.out or default_run_dir(cfg.name)
    ctx = run_pipeline(cfg, reg, out, resume=args.resume)
    print(f"run folder: {ctx.run_dir}")
    return 0
