"""Batch runs over many captures: one task per capture, on Ray or in this process (docs/batch.md).

``plan_jobs(manifest, out)`` builds the jobs, ``make_backend(address, opts)`` picks where they run,
``run_batch(jobs, out, backend)`` runs them and writes ``out/summary.json`` and ``out/summary.md``.
"""

from .config import BatchConfig, CaptureEntry, LocalCluster, Manifest, load_manifest
from .driver import plan_jobs, run_batch
from .runner import Backend, InProcess, Outcome, RayBackend, attempt, make_backend
from .summary import BatchSummary
from .task import Answer, CaptureJob, CaptureRecord, run_capture

__all__ = ["Answer", "Backend", "BatchConfig", "BatchSummary", "CaptureEntry", "CaptureJob", "CaptureRecord",
           "InProcess", "LocalCluster", "Manifest", "Outcome", "RayBackend", "attempt", "load_manifest",
           "make_backend", "plan_jobs", "run_batch", "run_capture"]
