"""`gautoao bench batch`: the batch runner in this process and on local Ray clusters of 1 and 2 CPUs.

Six tiny labelled simulated captures (64x48, 8 frames, 10 fit steps: fixed costs weigh as much as
they can) run through :func:`gautoao_core.batch.driver.run_batch`: in this process, then on a local
Ray cluster with one CPU and with two, each after a warm-up batch of two captures (so workers have
imported torch and loaded the numba cache). Reported: the wall time of each batch, the time spent
inside the tasks, and Ray's per-task overhead (wall minus the tasks' own time, one worker) with the
round trip of an empty task. Threads are pinned to one per task so a task is one core.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path
from typing import Any

from ..logs import detail

OBJECTS = ("mug", "hammer", "knife", "screwdriver", "spray_bottle", "sunflowers")
SMALL = ["reconstruct.iterations=10", "reconstruct.fit.init_max_points=800", "reconstruct.fit.shading.model=none",
         "query.heatmap_views=0", "reconstruct.splatter={plugin: cpu, threads: 1}"]


def _captures(root: Path, objects: tuple[str, ...]) -> list[Path]:
    import shutil

    from ..batch.config import base_data
    from ..config import apply_overrides, load_config
    from ..pipeline import run_pipeline
    from ..registry import load_registry

    out = []
    for obj in objects:
        data = apply_overrides(base_data(None), ["stages=[capture]", f"capture.camera.object={obj}",
                                                 "capture.camera.width=64", "capture.camera.height=48",
                                                 "capture.trajectory.steps=4"])
        with detail():  # the stages' own lines show at -v
            run_pipeline(load_config(data=data), load_registry(), root / f"{obj}-run")
        shutil.move(root / f"{obj}-run" / "capture", root / obj)
        out.append(root / obj)
    return out


def _batch(captures: list[Path], out: Path, backend: Any) -> tuple[float, float]:
    """(wall s, seconds inside the tasks) of one batch."""
    from ..batch.config import CaptureEntry, Manifest
    from ..batch.driver import plan_jobs, run_batch

    jobs = plan_jobs(Manifest(captures=[CaptureEntry(path=p) for p in captures]), out, SMALL)
    t0 = time.perf_counter()
    with detail():
        summary = run_batch(jobs, out, backend)
    wall = time.perf_counter() - t0
    bad = [c.name for c in summary.captures if c.status != "ok"]
    if bad:
        from ..errors import GautoaoError

        raise GautoaoError(f"bench batch: captures failed: {bad}")
    return wall, sum(c.seconds or 0.0 for c in summary.captures)


def _noop(x: Any) -> Any:
    return x


def run(json: bool = False, quick: bool = False) -> list[dict[str, Any]]:
    from ..batch.config import BatchConfig, LocalCluster
    from ..batch.runner import InProcess, RayBackend, attempt

    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ.setdefault(var, "1")  # inherited by Ray's workers: one task is one core
    objects = OBJECTS[:2] if quick else OBJECTS
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="gautoao-bench-batch-") as tmp:
        root = Path(tmp)
        caps = _captures(root / "captures", objects)
        warm = caps[:2]

        def row(backend_name: str, wall: float, inside: float, extra: dict[str, Any] | None = None) -> None:
            rows.append({"benchmark": "batch", "backend": backend_name, "captures": len(caps),
                         "wall_s": round(wall, 2), "inside_tasks_s": round(inside, 2),
                         "load_average": [round(x, 2) for x in os.getloadavg()], **(extra or {})})

        inproc = InProcess(BatchConfig())
        _batch(warm, root / "warm-inprocess", inproc)
        wall, inside = _batch(caps, root / "inprocess", inproc)
        row("in-process", wall, inside)
        for cpus in (1, 2):
            ray_backend = RayBackend(BatchConfig(local=LocalCluster(num_cpus=cpus)))
            try:
                _batch(warm, root / f"warm-ray{cpus}", ray_backend)
                wall, inside = _batch(caps, root / f"ray{cpus}", ray_backend)
                extra: dict[str, Any] = {"workers": cpus}
                if cpus == 1:  # one task at a time: what the wall time adds to the tasks is Ray's
                    extra["overhead_per_task_s"] = round((wall - inside) / len(caps), 3)
                    t0 = time.perf_counter()
                    n = 20
                    for _ in ray_backend.map(_noop, [(str(i), i) for i in range(n)]):
                        pass
                    extra["empty_task_round_trip_ms"] = round((time.perf_counter() - t0) / n * 1e3, 1)
                row(f"ray, {cpus} worker{'s' if cpus > 1 else ''}", wall, inside, extra)
            finally:
                ray_backend.close()
        t0 = time.perf_counter()
        for _ in range(1000):
            attempt(_noop, 0)
        rows.append({"benchmark": "batch", "backend": "in-process", "empty_task_us": round(
            (time.perf_counter() - t0) / 1000 * 1e6, 1)})
    by = {r["backend"]: r for r in rows if "wall_s" in r}
    if "ray, 1 worker" in by and "ray, 2 workers" in by:
        rows.append({"benchmark": "batch", "speedup_2_vs_1_workers": round(
            by["ray, 1 worker"]["wall_s"] / by["ray, 2 workers"]["wall_s"], 2)})
    if not json:
        for r in rows:
            print("  ".join(f"{k}={v}" for k, v in r.items() if k != "benchmark"))
    return rows
