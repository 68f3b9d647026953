"""`gautoao eval [CAPTURE...]`: the part-query evaluation table (both modes, three strengths)."""

from __future__ import annotations

import argparse
import copy
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..batch.config import base_data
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
             "confidence": e.confidence, "views": e.views} for e in evals]


@dataclass(frozen=True)
class _Job:
    """One unit of the evaluation, run by the batch runner (in this process or as a Ray task)."""

    data: dict[str, Any]
    run_dir: str
    every: int = 0


def _capture(job: _Job) -> None:
    from ..config import load_config
    from ..pipeline import run_pipeline
    from ..registry import load_registry

    run_pipeline(load_config(data=job.data), load_registry(), Path(job.run_dir), log=lambda m: None)


def _evaluate(job: _Job) -> dict[str, list[TaskEval]]:
    from ..registry import load_registry

    return build_and_evaluate(job.data, load_registry(), Path(job.run_dir), holdout_every=job.every, log=lambda m: None)


def _run_all(backend: Any, fn: Any, jobs: dict[str, _Job], say: Any) -> dict[str, Any]:
    """Every job's value by key; the first failure stops the evaluation with its message."""
    done: dict[str, Any] = {}
    t0 = time.perf_counter()
    for key, out in backend.map(fn, list(jobs.items())):
        if not out.ok:
            raise GautoaoError(f"eval: {key}: {out.error}")
        done[key] = out.value
        if out.value is not None:
            s = {m: summarise_tasks(lst) for m, lst in out.value.items()}
            say(f"[eval] {key}: " + ", ".join(f"{m} mIoU {v['miou']:.1f} acc {v['accuracy']:.1f}" for m, v in s.items())
                + f" ({time.perf_counter() - t0:.0f} s since start)")
    return done


def run(args: argparse.Namespace) -> int:
    from ..batch import BatchConfig, make_backend
    from ..commands._common import default_run_dir

    overrides = (QUICK if args.quick else []) + list(args.override)
    base = apply_overrides(base_data(args.config), overrides)
    out = (args.out or default_run_dir("eval")).resolve()
    out.mkdir(parents=True, exist_ok=True)
    quiet = (lambda m: None) if args.json else (lambda m: print(m, flush=True))
    per: dict[str, dict[str, list[TaskEval]]] = {"gautoao": {}, "langsplat": {}}
    detail: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    captures = [Path(p) for p in args.captures]
    todo: list[tuple[str, Path, dict[str, float | None]]]
    backend = make_backend(getattr(args, "ray", None) or "none", BatchConfig(), log=quiet)
    try:
        if captures:
            todo = [(p.resolve().name, p.resolve(), {"as-configured": None}) for p in captures]
        else:
            from gautoao_plugins.sim.objects import OBJECT_NAMES  # the simulated library

            objects = args.objects or list(OBJECT_NAMES)
            unknown = sorted(set(objects) - set(OBJECT_NAMES))
            if unknown:
                raise GautoaoError(f"eval: unknown object(s) {unknown}; the simulated library has {list(OBJECT_NAMES)}")
            strengths: dict[str, float | None] = {s: STRENGTHS[s] for s in (args.strengths or list(STRENGTHS))}
            todo = [(obj, out / obj / "capture", strengths) for obj in objects]
            shots = {obj: _Job(apply_overrides(copy.deepcopy(base), [f"capture.camera.object={obj}", "stages=[capture]"]),
                               str(out / obj)) for obj, cap, _ in todo if not (cap / "transforms.json").exists()}
            if shots:
                quiet(f"[eval] capturing {', '.join(shots)} ({backend.name}) ...")
                _run_all(backend, _capture, shots, quiet)
        jobs: dict[str, _Job] = {}
        for name, cap_dir, each in todo:
            for sname, value in each.items():
                data = copy.deepcopy(base) if value is None else _with_strength(base, value)
                data.setdefault("capture", {})["input"] = str(cap_dir)
                jobs[f"{name} / {sname}"] = _Job(data, str(out / name / sname), args.every)
        results = _run_all(backend, _evaluate, jobs, quiet)
    finally:
        backend.close()
    for name, _, each in todo:  # in job order, whatever order the tasks finished in
        for sname in each:
            for mode, lst in results[f"{name} / {sname}"].items():
                per[mode].setdefault(sname, []).extend(lst)
                detail.extend(_rows(lst, name, sname))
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
