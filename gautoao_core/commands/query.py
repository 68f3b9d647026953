"""`gautoao query RUN --object ... --task ...`: answer on a built scene without refitting."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ._common import add_overrides, registry


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("query", help="answer a task on a built scene (no refitting)")
    p.add_argument("run", type=Path, help="run folder with scene/ (and capture/, config.yaml) from `gautoao run`")
    p.add_argument("--object", help="object phrase (default: the capture's labels.json description)")
    p.add_argument("--task", action="append", default=[], help="task, e.g. 'put it into the vase' (repeatable)")
    p.add_argument("--part", help="skip the part selectors and query this part")
    p.add_argument("--mode", choices=["gautoao", "langsplat"], help="query mode (default: the config's)")
    p.add_argument("--out", type=Path, help="where results/ and report.html go (default: the run folder)")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    add_overrides(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from gautoao_core.config import load_config, resolve
    from gautoao_core.errors import GautoaoError
    from gautoao_core.query.report import write_report
    from gautoao_core.query.stage import answer_all, scene_context

    run_dir = args.run
    scene_dir = run_dir / "scene" if (run_dir / "scene").is_dir() else run_dir
    if not scene_dir.is_dir():
        raise GautoaoError(f"{run_dir}: no such run folder")
    cfg_path = run_dir / "config.yaml"
    overrides = list(args.override) + ([f"query.mode={args.mode}"] if args.mode else [])
    cfg = load_config(cfg_path if cfg_path.exists() else None, overrides)
    reg = registry()
    resolve(cfg, reg, stages=["preprocess", "reconstruct", "query"])
    cap_dir = run_dir / "capture"
    if cfg.capture.input is not None:
        cap_dir = cfg.capture.input if cfg.capture.input.is_absolute() else (run_dir / cfg.capture.input)
    sc = scene_context(scene_dir, cap_dir if cap_dir.exists() else None, reg, cfg.preprocess.clip,
                       cfg.reconstruct.splatter, cfg.query)
    tasks = [(t, args.part) for t in args.task] if args.task else None
    if tasks is None and args.part:
        tasks = [(t.task, args.part) for t in (cfg.query.tasks or [])] or [(t["task"], args.part) for t in sc.tasks]
    out = args.out or run_dir
    results = answer_all(sc, cfg.query, reg, out, object_phrase=args.object, tasks=tasks,
                         log=(lambda m: None) if args.json else print)
    from gautoao_core.query.answer import slug

    write_report(out, results, [out / "results" / slug(r["task"]) for r in results], capture_views=[],
                 scene_dir=scene_dir)
    if args.json:
        print(json.dumps([{k: r[k] for k in ("object", "task", "part", "T_E_O", "confidence", "counts")} for r in results],
                         indent=2))
    else:
        for r in results:
            print(f"\n{r['task']!r} -> {r['part']}  (confidence {r['confidence']:.2f})")
            print("T_E_O =")
            for row in r["T_E_O"]:
                print("  [" + "  ".join(f"{v:+.4f}" for v in row) + "]")
        print(f"\nresults: {out / 'results'}   report: {out / 'report.html'}")
    return 0
