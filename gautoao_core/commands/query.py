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
    from gautoao_core.api import Scene
    from gautoao_core.query.answer import slug
    from gautoao_core.query.report import write_report

    overrides = list(args.override) + ([f"query.mode={args.mode}"] if args.mode else [])
    scene = Scene.load(args.run, overrides=overrides, registry=registry())
    if args.task:
        tasks = [(t, args.part) for t in args.task]
    else:
        tasks = scene.configured_tasks()
        if args.part:
            tasks = [(t, args.part) for t, _ in tasks]
    out = args.out or args.run
    results = scene.answer_tasks(tasks, object=args.object, T_W_E=scene.capture_T_W_E, out=out)
    write_report(out, results, [out / "results" / slug(r.task) for r in results], capture_views=[],
                 scene_dir=args.run / "scene" if (args.run / "scene").is_dir() else args.run)
    if args.json:
        print(json.dumps([r.model_dump(mode="json", include={"object", "task", "part", "T_E_O", "confidence", "counts"})
                          for r in results],
                         indent=2))
    else:
        for r in results:
            print(f"\n{r.task!r} -> {r.part}  (confidence {r.confidence:.2f})")
            print("T_E_O =")
            for row in r.T_E_O:
                print("  [" + "  ".join(f"{v:+.4f}" for v in row) + "]")
        print(f"\nresults: {out / 'results'}   report: {out / 'report.html'}")
    return 0
