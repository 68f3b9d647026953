"""The part-query evaluation of ``gautoao eval [CAPTURE...]``: both query modes, the corruption
strengths of a simulated world's models, the table and ``eval.json`` / ``eval.md``.

Without capture folders the objects of an evaluation world (a plugin's ``gautoao_worlds`` hook,
:class:`~gautoao_core.contributions.WorldSpec`) are captured first, then evaluated at each strength
of its corruption knob; capture folders with labels are evaluated as they are configured.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..capture import atomic_write_bytes, atomic_write_json
from ..config import apply_overrides
from ..errors import GautoaoError
from ..logs import detail, get_logger
from .evaluate import (
    STRENGTHS,
    TaskEval,
    build_and_evaluate,
    json_summary,
    summarise_modes,
    summarise_tasks,
    table_markdown,
)

log = get_logger("gautoao.eval")
#: Overrides of --quick: a smaller capture and fit (for a first look; figures differ from the full run).
QUICK = ["capture.camera.width=160", "capture.camera.height=120", "capture.trajectory.steps=12",
         "reconstruct.iterations=300"]


@dataclass
class EvalOutcome:
    """What an evaluation produced: the summary per mode and strength, its table, the files written."""

    summary: dict[str, Any]
    table: str
    files: list[Path]

    def json_summary(self) -> dict[str, Any]:
        return json_summary(self.summary)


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

    with detail():  # the stages' own lines show at -v
        run_pipeline(load_config(data=job.data), load_registry(), Path(job.run_dir))


def _evaluate(job: _Job) -> dict[str, list[TaskEval]]:
    from ..registry import load_registry

    with detail():
        return build_and_evaluate(job.data, load_registry(), Path(job.run_dir), holdout_every=job.every)


def _run_all(backend: Any, fn: Any, jobs: dict[str, _Job]) -> dict[str, Any]:
    """Every job's value by key; the first failure stops the evaluation with its message."""
    done: dict[str, Any] = {}
    t0 = time.perf_counter()
    for key, out in backend.map(fn, list(jobs.items())):
        if not out.ok:
            raise GautoaoError(f"eval: {key}: {out.error}")
        done[key] = out.value
        if out.value is not None:
            s = {m: summarise_tasks(lst) for m, lst in out.value.items()}
            log.info(f"{key}: " + ", ".join(f"{m} mIoU {v['miou']:.1f} acc {v['accuracy']:.1f}" for m, v in s.items())
                     + f" ({time.perf_counter() - t0:.0f} s since start)")
    return done


def evaluate_parts(base: dict[str, Any], out: Path, *, captures: Sequence[Path] = (), world: str | None = None,
                   objects: Sequence[str] | None = None, strengths: Sequence[str] | None = None, every: int = 6,
                   ray: str | None = None, overrides: Sequence[str] = ()) -> EvalOutcome:
    """Evaluate ``captures`` (folders with labels) or, without them, the objects of ``world`` (default:
    the only installed one) at ``strengths`` (names of :data:`STRENGTHS`); write eval.json and eval.md
    into ``out``. ``base``: the config data every job starts from."""
    from ..batch import BatchConfig, make_backend
    from ..registry import load_registry

    out.mkdir(parents=True, exist_ok=True)
    per: dict[str, dict[str, list[TaskEval]]] = {"gautoao": {}, "langsplat": {}}
    detail: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    todo: list[tuple[str, Path, dict[str, float | None]]]
    spec = None
    backend = make_backend(ray or "none", BatchConfig())
    try:
        if captures:
            todo = [(p.resolve().name, p.resolve(), {"as-configured": None}) for p in captures]
        else:
            spec = load_registry().world(world)
            library = list(spec.objects())
            chosen = list(objects or library)
            unknown = sorted(set(chosen) - set(library))
            if unknown:
                raise GautoaoError(f"eval: unknown object(s) {unknown}; the {spec.name} world has {library}")
            levels: dict[str, float | None] = {s: STRENGTHS[s] for s in (strengths or list(STRENGTHS))}
            todo = [(obj, out / obj / "capture", levels) for obj in chosen]
            shots = {obj: _Job(apply_overrides(copy.deepcopy(base), [*spec.capture_overrides(obj), "stages=[capture]"]),
                               str(out / obj)) for obj, cap, _ in todo if not (cap / "transforms.json").exists()}
            if shots:
                log.info(f"capturing {', '.join(shots)} ({backend.name}) ...")
                _run_all(backend, _capture, shots)
        jobs: dict[str, _Job] = {}
        for name, cap_dir, each in todo:
            for sname, value in each.items():
                data = copy.deepcopy(base) if value is None or spec is None else spec.with_strength(base, value)
                data.setdefault("capture", {})["input"] = str(cap_dir)
                jobs[f"{name} / {sname}"] = _Job(data, str(out / name / sname), every)
        results = _run_all(backend, _evaluate, jobs)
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
                                          "overrides": list(overrides), "holdout_every": every})
    atomic_write_bytes(out / "eval.md", ("# GauTOAO evaluation\n\nmIoU / localisation accuracy / 3D IoU in percent "
                                         "(protocol: docs/evaluation.md).\n\n" + table).encode())
    return EvalOutcome(summary, table, [out / "eval.json", out / "eval.md"])
