"""`gautoao eval [CAPTURE...]`: the part-query evaluation table (both modes, three strengths)."""

from __future__ import annotations

import argparse
import copy
import json
import time
from pathlib import Path
from typing import Any

import yaml

from ..capture import atomic_write_bytes, atomic_write_json
from ..config import apply_overrides
from ..errors import GautoaoError
from .evaluate import (
    STRENGTHS,
    TaskEval,
    build_and_evaluate,
    json_summary,
    summarise_modes,
    summarise_tasks,
    table_markdown,
)

#: Overrides of --quick: a smaller capture and fit (for a first look; figures differ from the full run).
QUICK = ["capture.camera.width=160", "capture.camera.height=120", "capture.trajectory.steps=12",
         "reconstruct.iterations=300"]


def _base_config(config: Path | None, overrides: list[str]) -> dict[str, Any]:
    from importlib import resources

    text = config.read_text() if config else resources.files("gautoao_core").joinpath("presets/demo.yaml").read_text()
    data = yaml.safe_load(text) or {}
    return apply_overrides(data, overrides)


def _with_strength(data: dict[str, Any], value: float) -> dict[str, Any]:
    d = copy.deepcopy(data)
    for key in ("segmenter", "clip", "dino"):
        ref = d.setdefault("preprocess", {}).setdefault(key, {"plugin": {"segmenter": "sim-sam", "clip": "sim-clip",
                                                                         "dino": "sim-dino"}[key]})
        if not str(ref.get("plugin", "")).startswith("sim-"):
            raise GautoaoError(f"eval: corruption strengths apply to the simulated models; preprocess.{key} is "
                               f"'{ref.get('plugin')}' (evaluate real captures with `gautoao eval CAPTURE...`)")
        ref["strength"] = value
    return d


def _rows(evals: list[TaskEval], obj: str, strength: str) -> list[dict[str, Any]]:
    return [{"object": obj, "strength": strength, "mode": e.mode, "task": e.task, "part": e.part,
             "iou3d": e.iou3d, "class": e.part_class, "pose_mm": e.pose_mm, "pose_deg": e.pose_deg,
             "views": e.views} for e in evals]


def run(args: argparse.Namespace) -> int:
    from ..commands._common import default_run_dir, registry
    from ..config import load_config
    from ..pipeline import run_pipeline

    reg = registry()
    overrides = (QUICK if args.quick else []) + list(args.override)
    base = _base_config(args.config, overrides)
    out = (args.out or default_run_dir("eval")).resolve()
    out.mkdir(parents=True, exist_ok=True)
    quiet = (lambda m: None) if args.json else (lambda m: print(m, flush=True))
    per: dict[str, dict[str, list[TaskEval]]] = {"gautoao": {}, "langsplat": {}}
    detail: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    captures = [Path(p) for p in args.captures]
    if captures:
        jobs = [(p.resolve().name, p.resolve(), {"as-configured": None}) for p in captures]
    else:
        from gautoao_plugins.sim.objects import OBJECT_NAMES  # the simulated library

        objects = args.objects or list(OBJECT_NAMES)
        unknown = sorted(set(objects) - set(OBJECT_NAMES))
        if unknown:
            raise GautoaoError(f"eval: unknown object(s) {unknown}; the simulated library has {list(OBJECT_NAMES)}")
        strengths = {s: STRENGTHS[s] for s in (args.strengths or list(STRENGTHS))}
        jobs = []
        for obj in objects:
            cap_dir = out / obj / "capture"
            if not (cap_dir / "transforms.json").exists():
                data = apply_overrides(copy.deepcopy(base), [f"capture.camera.object={obj}", "stages=[capture]"])
                quiet(f"[eval] capturing {obj} ...")
                run_pipeline(load_config(data=data), reg, out / obj, log=lambda m: None)
            jobs.append((obj, cap_dir, strengths))
    for name, cap_dir, strengths in jobs:
        for sname, value in strengths.items():
            data = copy.deepcopy(base) if value is None else _with_strength(base, value)
            data.setdefault("capture", {})["input"] = str(cap_dir)
            t = time.perf_counter()
            evals = build_and_evaluate(data, reg, out / name / sname, holdout_every=args.every, log=lambda m: None)
            for mode, lst in evals.items():
                per[mode].setdefault(sname, []).extend(lst)
                detail.extend(_rows(lst, name, sname))
            s = {m: summarise_tasks(lst) for m, lst in evals.items()}
            quiet(f"[eval] {name} / {sname}: " + ", ".join(
                f"{m} mIoU {v['miou']:.1f} acc {v['accuracy']:.1f}" for m, v in s.items()) + f" ({time.perf_counter() - t:.0f} s)")
    summary = summarise_modes(per)
    table = table_markdown(summary)
    atomic_write_json(out / "eval.json", {"summary": summary, "detail": detail, "seconds": time.perf_counter() - t0,
                                          "overrides": overrides, "holdout_every": args.every})
    atomic_write_bytes(out / "eval.md", ("# GauTOAO evaluation\n\nmIoU / localisation accuracy / 3D IoU in percent "
                                         "(protocol: docs/evaluation.md).\n\n" + table).encode())
    if args.json:
        print(json.dumps(json_summary(summary), indent=2))
    else:
        print(table, end="")
        print(f"saved: {out / 'eval.json'}, {out / 'eval.md'}")
    return 0
