"""`gautoao bench fit_steps`: fit steps against held-out PSNR and part-query mIoU (the steps curve).

For each object of the simulated evaluation world and each step count (``reconstruct.iterations``)
it runs, on the demo preset at the default corruption strength:

* the part-query evaluation of ``gautoao eval --strengths default --objects OBJ`` (every 6th frame
  held out): GauTOAO (two-stage) mIoU, localisation accuracy and 3D IoU;
* the reconstruction evaluation of ``gautoao eval recon`` on the same capture (every 8th frame held
  out, masks from the capture as ``eval recon`` takes them): held-out PSNR, depth error, Gaussians.

Each row also carries the wall and process CPU seconds of the two evaluations and the load average
before and after (timings on a shared machine are read by their CPU time). The last rows give the
mean over the objects per step count. ``--quick``: 160x120, 12 wrist angles (a smoke run).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path
from typing import Any

from gautoao_core.query.eval_runner import QUICK

DEFAULT_STEPS = (400, 800, 1200)
DEFAULT_OBJECTS = ("hammer", "mug", "sunflowers")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--steps", type=int, nargs="+", default=list(DEFAULT_STEPS), metavar="N",
                   help=f"fit step counts (default: {' '.join(map(str, DEFAULT_STEPS))})")
    p.add_argument("--objects", nargs="+", default=list(DEFAULT_OBJECTS), metavar="NAME",
                   help=f"simulated objects (default: {' '.join(DEFAULT_OBJECTS)})")
    p.add_argument("--out", default=None, metavar="DIR", help="keep the run folders here (default: a temporary folder)")


def run(json: bool = False, quick: bool = False, steps: list[int] | None = None, objects: list[str] | None = None,
        out: str | None = None) -> list[dict[str, Any]]:
    from gautoao_core.errors import ConfigError

    steps = list(steps or DEFAULT_STEPS)
    if any(s < 1 for s in steps):
        raise ConfigError(f"--steps {steps}: every step count must be at least 1")
    work = Path(out or tempfile.mkdtemp(prefix="gautoao-bench-fit-steps-"))
    say = (lambda m: None) if json else (lambda m: print(m, flush=True))
    rows = [measure(obj, n, work / f"steps-{n}", quick=quick) for n in steps for obj in (objects or DEFAULT_OBJECTS)]
    for r in rows:
        say(f"{r['object']:<14} {r['steps']:>5} steps: held-out PSNR {r['psnr']:.2f} dB, mIoU {r['miou']:.1f}, "
            f"acc. {r['accuracy']:.1f}, {r['gaussians']} Gaussians, {r['cpu_s']:.0f} CPU s")
    means = mean_rows(rows)
    for r in means:
        say(f"{'mean':<14} {r['steps']:>5} steps: held-out PSNR {r['psnr']:.2f} dB, mIoU {r['miou']:.1f}, "
            f"acc. {r['accuracy']:.1f}")
    return rows + means


def measure(obj: str, steps: int, work: Path, *, quick: bool = False) -> dict[str, Any]:
    """One point of the curve: ``obj`` fitted for ``steps`` steps, queried and scored on held-out frames."""
    from gautoao_core.batch.config import base_data
    from gautoao_core.config import apply_overrides, load_config, resolve
    from gautoao_core.query.eval_runner import evaluate_parts
    from gautoao_core.reconstruct.eval_recon import evaluate_capture
    from gautoao_core.registry import load_registry

    overrides = (QUICK if quick else []) + [f"reconstruct.iterations={steps}"]
    load0 = os.getloadavg()
    wall0, cpu0 = time.perf_counter(), time.process_time()
    parts = evaluate_parts(apply_overrides(base_data(None), overrides), work, objects=[obj], strengths=["default"],
                           overrides=overrides)
    q = parts.summary["gautoao"]["default"]
    wall1, cpu1 = time.perf_counter(), time.process_time()
    registry = load_registry()
    cfg = load_config(data=apply_overrides(base_data(None), overrides))
    resolve(cfg, registry, stages=["reconstruct"])
    rec = evaluate_capture(work / obj / "capture", cfg.reconstruct, registry, every=8, seed=cfg.seed,
                           log=lambda m: None)
    wall2, cpu2 = time.perf_counter(), time.process_time()
    depth = rec["depth_abs_err_m"]
    return {"benchmark": "fit_steps", "object": obj, "steps": steps,
            "psnr": rec["psnr"], "depth_mm": None if depth is None else round(1000 * depth, 2),
            "gaussians": rec["n_gaussians"],
            "miou": round(q["miou"], 2), "accuracy": round(q["accuracy"], 2), "iou3d": round(q["iou3d"], 2),
            "query_eval_wall_s": round(wall1 - wall0, 1), "query_eval_cpu_s": round(cpu1 - cpu0, 1),
            "recon_eval_wall_s": round(wall2 - wall1, 1), "recon_eval_cpu_s": round(cpu2 - cpu1, 1),
            "cpu_s": round(cpu2 - cpu0, 1),
            "load_average": {"start": [round(x, 2) for x in load0], "end": [round(x, 2) for x in os.getloadavg()]}}


def mean_rows(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per step count, the mean over the objects of PSNR, depth error, mIoU, accuracy and 3D IoU."""
    out = []
    for n in dict.fromkeys(r["steps"] for r in rows):
        sel = [r for r in rows if r["steps"] == n]
        mean = {k: round(sum(r[k] for r in sel) / len(sel), 2) for k in ("psnr", "miou", "accuracy", "iou3d")}
        depths = [r["depth_mm"] for r in sel if r["depth_mm"] is not None]
        out.append({"benchmark": "fit_steps", "object": "mean", "objects": [r["object"] for r in sel], "steps": n,
                    **mean, "depth_mm": round(sum(depths) / len(depths), 2) if depths else None,
                    "cpu_s": round(sum(r["cpu_s"] for r in sel), 1)})
    return out
