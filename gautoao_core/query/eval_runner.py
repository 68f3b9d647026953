"""The part-query evaluation of ``gautoao eval [CAPTURE...]``: both query modes, the corruption
strengths of a simulated world's models, the table and ``eval.json`` / ``eval.md``.

Without capture folders the objects of an evaluation world (a plugin's ``gautoao_worlds`` hook,
:class:`~gautoao_core.contributions.WorldSpec`) are captured first, then evaluated at each strength
of its corruption knob; capture folders with labels are evaluated as they are configured.
``rescore``: the fits an earlier evaluation left in the output folder are scored again with the
current query options (:func:`rescore_fitted`), with no preprocessing or fitting.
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
    missing_parts,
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
             "confidence": e.confidence, "truth_gaussians": e.truth_gaussians, "views": e.views} for e in evals]


@dataclass(frozen=True)
class _Job:
    """One unit of the evaluation, run by the batch runner (in this process or as a Ray task)."""

    data: dict[str, Any]
    run_dir: str
    every: int = 0
    rescore: bool = False


def _capture(job: _Job) -> None:
    from ..config import load_config
    from ..pipeline import run_pipeline
    from ..registry import load_registry

    with detail():  # the stages' own lines show at -v
        run_pipeline(load_config(data=job.data), load_registry(), Path(job.run_dir))


def _evaluate(job: _Job) -> dict[str, list[TaskEval]]:
    from ..registry import load_registry

    with detail():
        if job.rescore:
            return rescore_fitted(job.data, load_registry(), Path(job.run_dir), holdout_every=job.every)
        return build_and_evaluate(job.data, load_registry(), Path(job.run_dir), holdout_every=job.every)


#: The parts of a run's config that decide its fit: a rescore needs them unchanged.
FIT_KEYS = ("seed", "preprocess", "reconstruct")


def _fit_options(cfg: Any, registry: Any) -> dict[str, Any]:
    """The :data:`FIT_KEYS` of ``cfg`` (a loaded RunConfig) as the reconstruct stage resolves them:
    options added since a run wrote its config.yaml take their defaults, as in a config that does not
    name them."""
    from ..config import resolve, to_dict

    resolve(cfg, registry, stages=["reconstruct"])
    full = to_dict(cfg)
    return {key: full.get(key) for key in FIT_KEYS}


def _same_capture(run_dir: Path, now: str, then: str) -> bool:
    """Whether capture folder ``now`` is the one the fit in ``run_dir`` read from ``then``: the same
    path, or the same index files (:func:`~gautoao_core.capture.capture_digest`) as the run recorded
    in its run.json, or, for runs that record none, as ``then`` still has (a copied evaluation)."""
    from ..capture import capture_digest
    from ..pipeline import read_run_record

    if Path(now).resolve() == Path(then).resolve():
        return True
    mine = capture_digest(now)
    rec = read_run_record(run_dir)
    recorded = rec.capture_sha256 if rec is not None and rec.capture_sha256 else capture_digest(then)
    return mine is not None and mine == recorded


def rescore_fitted(cfg_data: dict[str, Any], registry: Any, run_dir: Path, *, holdout_every: int
                   ) -> dict[str, list[TaskEval]]:
    """Evaluate the fit already in ``run_dir`` (an earlier evaluation's) with the query options of
    ``cfg_data``. Refused when the run has no fit, when its fit was made with other preprocess or
    reconstruct options (options added since count with their defaults), of another capture (a
    moved or copied capture folder is the same capture when its index files are), or with other
    held-out frames: the figures would not be those of this config."""
    import yaml

    from ..capture import read_capture
    from ..config import load_config, resolve
    from ..errors import ConfigError
    from ..preprocess.records import FramesIndex
    from .evaluate import evaluate_run, held_out

    again = "run the evaluation without --rescore to fit it anew"
    if not (run_dir / "scene" / "meta.json").exists() or not (run_dir / "config.yaml").exists():
        raise GautoaoError(f"eval --rescore: {run_dir} holds no fit (scene/meta.json, config.yaml); {again}")
    then = yaml.safe_load((run_dir / "config.yaml").read_text(encoding="utf-8")) or {}
    cfg = load_config(data={**cfg_data, "stages": ["reconstruct"]})
    now_fit = _fit_options(cfg, registry)
    try:
        then_fit = _fit_options(load_config(data={**then, "stages": ["reconstruct"]}), registry)
    except ConfigError as exc:
        raise GautoaoError(f"eval --rescore: the config.yaml of the fit in {run_dir} does not load with this "
                           f"version ({exc}); {again}") from exc
    for key in FIT_KEYS:
        if now_fit[key] != then_fit[key]:
            raise GautoaoError(f"eval --rescore: the fit in {run_dir} was made with other '{key}' options; {again}")
    now_input, then_input = str(cfg.capture.input), str((then.get("capture") or {}).get("input"))
    if not _same_capture(run_dir, now_input, then_input):
        raise GautoaoError(f"eval --rescore: the fit in {run_dir} is of another capture than {now_input} (it read "
                           f"{then_input}); {again}")
    views = held_out(len(read_capture(Path(now_input), verify="none")), holdout_every)
    index = FramesIndex.read(run_dir / "preprocess" / FramesIndex.FILE)
    fitted_out = sorted(f.index for f in index.frames if f.reason == "held out for evaluation")
    if fitted_out != views:
        raise GautoaoError(f"eval --rescore: the fit in {run_dir} held out other frames than --every {holdout_every}; "
                           "give the --every it was fitted with, or " + again)
    resolve(cfg, registry, stages=["preprocess", "reconstruct", "query"])
    return evaluate_run(run_dir, cfg, registry, views)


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
                   ray: str | None = None, overrides: Sequence[str] = (), rescore: bool = False) -> EvalOutcome:
    """Evaluate ``captures`` (folders with labels) or, without them, the objects of ``world`` (default:
    the only installed one) at ``strengths`` (names of :data:`STRENGTHS`); write eval.json and eval.md
    into ``out``. ``base``: the config data every job starts from. ``rescore``: score the fits of an
    earlier evaluation into ``out`` again (:func:`rescore_fitted`) instead of building them."""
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
            if shots and rescore:
                raise GautoaoError(f"eval --rescore: {out} has no capture of {', '.join(shots)}; run the evaluation "
                                   "without --rescore first")
            if shots:
                log.info(f"capturing {', '.join(shots)} ({backend.name}) ...")
                _run_all(backend, _capture, shots)
        jobs: dict[str, _Job] = {}
        for name, cap_dir, each in todo:
            for sname, value in each.items():
                data = copy.deepcopy(base) if value is None or spec is None else spec.with_strength(base, value)
                data.setdefault("capture", {})["input"] = str(cap_dir)
                jobs[f"{name} / {sname}"] = _Job(data, str(out / name / sname), every, rescore)
        results = _run_all(backend, _evaluate, jobs)
    finally:
        backend.close()
    for name, _, each in todo:  # in job order, whatever order the tasks finished in
        for sname in each:
            for mode, lst in results[f"{name} / {sname}"].items():
                per[mode].setdefault(sname, []).extend(lst)
                detail.extend(_rows(lst, name, sname))
    summary = summarise_modes(per)
    missing = missing_parts(detail)
    table = table_markdown(summary)
    if missing:
        log.warning("not in the reconstruction (seen in the views, no Gaussian carries them): " + "; ".join(missing))
        table += "\nNot in the reconstruction (the views show them, no Gaussian carries them): " + "; ".join(missing) + ".\n"
    atomic_write_json(out / "eval.json", {"summary": summary, "detail": detail, "seconds": time.perf_counter() - t0,
                                          "overrides": list(overrides), "holdout_every": every,
                                          "rescored": rescore, "missing": missing})
    atomic_write_bytes(out / "eval.md", ("# GauTOAO evaluation\n\nmIoU / localisation accuracy / 3D IoU in percent "
                                         "(protocol: docs/evaluation.md).\n\n" + table).encode())
    return EvalOutcome(summary, table, [out / "eval.json", out / "eval.md"])
