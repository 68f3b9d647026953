"""One capture's task: the pipeline into ``DIR/<name>/`` (and its evaluation when it has labels).

The task writes ``task.json`` (process id and host, at start) and ``batch.json`` (its
:class:`CaptureRecord`, last), so a finished folder is recognisable and a running one traceable.
"""

from __future__ import annotations

import math
import os
import socket
import time
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, Field

from ..capture import atomic_write_bytes, atomic_write_json
from ..errors import GautoaoError
from ..logs import detail, to_file
from ..truth import GroundTruthInfo

#: The stages a batch task runs (the capture folder exists already).
BATCH_STAGES = ["preprocess", "reconstruct", "query"]
RECORD_FILE = "batch.json"
TASK_FILE = "task.json"


class CaptureJob(BaseModel):
    """Everything a worker needs to run one capture (small, picklable; paths absolute)."""

    name: str
    capture: str
    run_dir: str
    config: dict[str, Any] = Field(description="Raw config data (overrides applied, capture.input set).")
    config_sha256: str
    holdout_every: int = 6


class Answer(BaseModel):
    task: str
    part: str
    T_E_O: list[list[float]]
    confidence: float


class CaptureRecord(BaseModel):
    """One capture's line of the summary."""

    name: str
    capture: str
    status: Literal["ok", "failed", "pending"]
    error: str | None = None
    answers: list[Answer] = Field(default_factory=list)
    timings_s: dict[str, float] = Field(default_factory=dict, description="Stage -> seconds (run.json).")
    evaluation: dict[str, dict[str, float | None]] | None = Field(default=None, description=(
        "Query mode -> miou, accuracy, iou3d (percent), n; None without labels."))
    seconds: float | None = None
    config_sha256: str | None = None


def _clean(d: dict[str, float]) -> dict[str, float | None]:
    return {k: (None if isinstance(v, float) and math.isnan(v) else float(v)) for k, v in d.items()}


def _task_list(cfg: Any, truth: GroundTruthInfo | None) -> list[str]:
    if cfg.query.tasks is not None:
        return [t.task for t in cfg.query.tasks]
    return [t.task for t in truth.tasks] if truth is not None else []


def read_answers(run_dir: Path, tasks: list[str]) -> list[Answer]:
    """The query stage's result.json of each task, in task order."""
    from ..query.answer import slug
    from ..query.result import RESULT_FILE, ResultRecord

    out = []
    for t in tasks:
        r = ResultRecord.read(run_dir / "results" / slug(t) / RESULT_FILE)
        out.append(Answer(task=r.task, part=r.part, T_E_O=r.T_E_O, confidence=r.confidence))
    return out


def run_capture(job: CaptureJob) -> CaptureRecord:
    """Run the batch stages on one capture into ``job.run_dir``; evaluate when it has labels. The stages'
    log lines go to ``job.run_dir/batch.log``."""
    t0 = time.perf_counter()
    run_dir = Path(job.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / RECORD_FILE).unlink(missing_ok=True)
    atomic_write_json(run_dir / TASK_FILE, {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time()})
    # the task's own log, beside its outputs (a worker's stderr is not the user's; in process only -v shows it)
    with to_file(run_dir / "batch.log"), detail():
        return _run_stages(job, run_dir, t0)


def _run_stages(job: CaptureJob, run_dir: Path, t0: float) -> CaptureRecord:
    from ..capture import read_capture
    from ..config import load_config, resolve
    from ..pipeline import read_run_record, run_pipeline
    from ..query.evaluate import evaluate_run, held_out, mark_held_out, summarise_tasks
    from ..registry import load_registry

    cap = read_capture(job.capture, verify="none")
    labelled = job.holdout_every > 0 and cap.ground_truth is not None and bool(cap.ground_truth.tasks)
    reg = load_registry()
    run_pipeline(load_config(data={**job.config, "stages": ["preprocess"]}), reg, run_dir)
    views = held_out(len(cap), job.holdout_every) if labelled else []
    if views:
        mark_held_out(run_dir / "preprocess", views)
    cfg = load_config(data={**job.config, "stages": ["reconstruct", "query"]})
    run_pipeline(cfg, reg, run_dir)
    answers = read_answers(run_dir, _task_list(cfg, cap.ground_truth))
    evaluation = None
    if labelled:
        resolve(cfg, reg, stages=BATCH_STAGES)
        evaluation = {m: _clean(summarise_tasks(lst)) for m, lst in evaluate_run(run_dir, cfg, reg, views).items()}
    run = read_run_record(run_dir)
    if run is None or not run.complete(BATCH_STAGES):
        raise GautoaoError(f"{run_dir}: run.json does not record every stage {BATCH_STAGES}")
    rec = CaptureRecord(name=job.name, capture=job.capture, status="ok", answers=answers, timings_s=run.timings_s,
                        evaluation=evaluation, seconds=round(time.perf_counter() - t0, 3),
                        config_sha256=job.config_sha256)
    atomic_write_bytes(run_dir / RECORD_FILE, rec.model_dump_json(indent=2).encode())
    return rec
