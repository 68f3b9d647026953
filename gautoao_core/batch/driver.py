"""The batch driver: plan one job per capture, skip finished ones (--resume), run the rest on a
backend, and keep DIR/summary.json and DIR/summary.md current as tasks finish."""

from __future__ import annotations

import copy
import time
from collections.abc import Sequence
from pathlib import Path

from ..capture import atomic_write_bytes
from ..config import apply_overrides, load_config
from ..errors import GautoaoError
from ..logs import get_logger
from ..pipeline import config_digest, read_run_record
from ..progress import progress
from .config import Manifest, base_data
from .runner import Backend
from .summary import BatchSummary, summarise, write_summary
from .task import BATCH_STAGES, RECORD_FILE, CaptureJob, CaptureRecord, run_capture

log = get_logger(__name__)
#: Least seconds between two summary rewrites while tasks finish (the last one is always written):
#: a summary of 10,000 captures is megabytes, rewritten on every finish it would cost gigabytes.
SUMMARY_EVERY_S = 2.0


def plan_jobs(manifest: Manifest, out: Path, overrides: Sequence[str] = ()) -> list[CaptureJob]:
    """One job per manifest capture: the base config with the manifest's, the command line's and the
    capture's own overrides (in that order), its capture folder and tasks. Validates every config."""
    base = base_data(manifest.config)
    if manifest.config is None:  # the demo preset's tasks are the sunflowers'; use each capture's labels
        base.setdefault("query", {})["tasks"] = None
    jobs: list[CaptureJob] = []
    seen: dict[str, Path] = {}
    for entry in manifest.captures:
        name = entry.run_name
        if name in seen:
            raise GautoaoError(f"batch: two captures share the run folder name '{name}' ({seen[name]}, {entry.path}); "
                               "give one a `name:` in the manifest")
        seen[name] = entry.path
        data = apply_overrides(copy.deepcopy(base), [*manifest.overrides, *overrides, *entry.overrides])
        data.setdefault("capture", {})["input"] = str(entry.path.resolve())
        data["name"] = name
        if entry.tasks is not None:
            data.setdefault("query", {})["tasks"] = [t.model_dump() for t in entry.tasks]
        data["stages"] = list(BATCH_STAGES)
        cfg = load_config(data=copy.deepcopy(data))
        jobs.append(CaptureJob(name=name, capture=str(entry.path.resolve()), run_dir=str((out / name).resolve()),
                               config=data, config_sha256=config_digest(cfg),
                               holdout_every=manifest.batch.holdout_every))
    if not jobs:
        raise GautoaoError("batch: no captures; name capture folders or a --manifest that lists them")
    return jobs


def _finished(job: CaptureJob) -> CaptureRecord | None:
    """The record of a run folder that is complete for this job's config, else None.

    Raises GautoaoError when the folder holds a run of another config (never mix two in one folder)."""
    run_dir = Path(job.run_dir)
    run = read_run_record(run_dir)
    if run is None:
        return None
    if run.config_sha256 != job.config_sha256:
        raise GautoaoError(f"batch: {run_dir} holds a run of another config; resume with the same config and "
                           "overrides, or use another --out")
    path = run_dir / RECORD_FILE
    if not run.complete(BATCH_STAGES) or not path.exists():
        return None
    rec = CaptureRecord.model_validate_json(path.read_text())
    return rec if rec.status == "ok" and rec.config_sha256 == job.config_sha256 else None


def _failed(job: CaptureJob, error: str, detail: str | None) -> CaptureRecord:
    run_dir = Path(job.run_dir)
    if detail:
        run_dir.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(run_dir / "error.txt", detail.encode(), durable=False)
    try:
        run = read_run_record(run_dir)
    except GautoaoError:
        run = None
    return CaptureRecord(name=job.name, capture=job.capture, status="failed", error=error,
                         timings_s=run.timings_s if run else {}, config_sha256=job.config_sha256)


def run_batch(jobs: list[CaptureJob], out: Path, backend: Backend, *, resume: bool = False) -> BatchSummary:
    """Run every job not finished yet; returns the final summary (also in out/summary.json, .md)."""
    out.mkdir(parents=True, exist_ok=True)
    records: dict[str, CaptureRecord] = {}
    for job in jobs:
        d = Path(job.run_dir)
        if d.exists() and any(d.iterdir()) and not resume:
            raise GautoaoError(f"batch: {d} exists; pass --resume to continue the batch in {out}, or use another --out")
        done = _finished(job) if resume else None
        records[job.name] = done or CaptureRecord(name=job.name, capture=job.capture, status="pending",
                                                  config_sha256=job.config_sha256)
    todo = [(j.name, j) for j in jobs if records[j.name].status == "pending"]
    if len(todo) < len(jobs):
        log.info(f"resume: {len(jobs) - len(todo)} of {len(jobs)} captures are complete, running {len(todo)}")
    by_name = {j.name: j for j in jobs}
    summary = summarise(list(records.values()), backend.name)
    write_summary(out, summary)
    written = time.monotonic()
    for name, outcome in progress(backend.map(run_capture, todo), total=len(todo), desc="batch", unit="capture"):
        if outcome.ok:
            records[name] = outcome.value
            log.info(f"{name}: ok ({len(outcome.value.answers)} answers, {outcome.value.seconds:.0f} s)")
        else:
            records[name] = _failed(by_name[name], outcome.error or "failed", outcome.detail)
            log.warning(f"{name}: failed: {outcome.error}")
        summary = summarise(list(records.values()), backend.name)
        if time.monotonic() - written >= SUMMARY_EVERY_S:
            write_summary(out, summary)
            written = time.monotonic()
    write_summary(out, summary)
    return summary
