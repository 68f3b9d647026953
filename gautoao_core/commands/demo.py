"""`gautoao demo [--out DIR] [--object NAME] [-o k=v ...]`: the main job in the simulated world.

Loads the demo preset (``gautoao_core/presets/demo.yaml``, the same file as ``configs/demo.yaml``),
captures the sunflower bouquet (or ``--object``) with the sim camera and arm into a run folder,
runs every stage the preset lists, and prints where the results are. No network, weights or
hardware are used.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ._common import add_overrides, default_run_dir, registry


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the pipeline on the simulated sunflower bouquet (no hardware, no weights)",
                       description=__doc__.split("\n\n")[1] if __doc__ else None)
    p.add_argument("--out", type=Path, help="run folder (default: a new runs/demo-NNN under the current folder)")
    p.add_argument("--object", metavar="NAME", help="simulated object to hold: sunflowers (default), mug, hammer, "
                   "knife, screwdriver, spray_bottle, or a hard case (padlock, flashlight, pen, jar, radio, probe; "
                   "plugins/sim/README.md); same as -o capture.camera.object=NAME")
    p.add_argument("--config", type=Path, help="use this config instead of the shipped demo preset")
    add_overrides(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from gautoao_core.config import load_config, preset_path
    from gautoao_core.errors import GautoaoError
    from gautoao_core.pipeline import run_pipeline

    overrides = list(args.override)
    if args.object:  # another object: answer its own labelled tasks instead of the bouquet's
        overrides[:0] = [f"capture.camera.object={args.object}", "query.tasks=null"]
    path = args.config or preset_path()
    if not Path(path).is_file():
        raise GautoaoError(f"demo preset {path} is missing; reinstall gautoao or pass --config configs/demo.yaml")
    cfg = load_config(path, overrides)
    out = args.out or default_run_dir(cfg.name)
    ctx = run_pipeline(cfg, registry(), out)
    print(f"run folder: {ctx.run_dir}")
    if "capture" in cfg.stages:
        print(f"capture:    {ctx.capture_dir} (transforms.json, images/, depth/, labels/, labels.json)")
    for name, folder in (("preprocess", ctx.preprocess_dir), ("reconstruct", ctx.scene_dir), ("query", ctx.results_dir)):
        if name in cfg.stages:
            print(f"{name + ':':<11} {folder}")
    if "query" in cfg.stages:
        _print_answers(ctx.results_dir)
    report = ctx.run_dir / "report.html"
    if report.exists():
        print(f"report:     {report}")
    return 0


def _print_answers(results_dir: Path) -> None:
    from gautoao_core.query.result import read_results

    for _, r in read_results(results_dir):
        print(f"\ntask {r.task!r} -> part {r.part!r} (confidence {r.confidence:.2f}, {r.counts.part} Gaussians)")
        print("  T_E_O (part pose in the end-effector frame, metres):")
        for row in r.T_E_O:
            print("    [" + "  ".join(f"{v:+.4f}" for v in row) + "]")
    print()
