"""Reconstruct-stage timings on the default demo capture (sim sunflowers, 48 frames at 320x240).

Builds the capture and its preprocess output with the pipeline (as ``gautoao demo`` does), then
runs the reconstruct stage with ``lift.mode: both`` and reports the time of each step: poses,
initialisation, the fit, learning-free lifting of all feature sets (3 CLIP levels + DINO), and
the optimisation-based LangSplat lifting (autoencoder + latent field) on the same Gaussians.
The stage total that the 90 s target refers to is the stage's wall time without the LangSplat
lifting, i.e. what a run with the default ``lift.mode: learning-free`` waits for: poses, init,
the fit with its setup, reading the 2D features, learning-free lifting and saving. ``--quick``
uses 8 frames at 160x120 and 50 fit steps (a smoke run, not a measurement).
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path


def run(json: bool = False, quick: bool = False, out: str | None = None) -> list[dict]:
    from gautoao_core.config import load_config, preset_path, resolve
    from gautoao_core.pipeline import run_pipeline
    from gautoao_core.reconstruct.stage import build_scene
    from gautoao_core.registry import load_registry

    registry = load_registry()
    work = Path(out or tempfile.mkdtemp(prefix="gautoao-bench-recon-"))
    over = ["stages=[capture,preprocess]"]
    if quick:
        over += ["capture.trajectory.steps=4", "capture.camera.width=160", "capture.camera.height=120",
                 "reconstruct.iterations=50", "reconstruct.lift.ae_iterations=50", "reconstruct.lift.latent_iterations=20"]
    over += ["reconstruct.lift.mode=both"]
    cfg = load_config(preset_path(), over)
    t0 = time.perf_counter()
    if not (work / "preprocess" / "frames.json").exists():
        run_pipeline(cfg, registry, work)
    t_inputs = time.perf_counter() - t0
    resolve(cfg, registry, stages=["reconstruct"])
    from gautoao_core.capture import read_capture

    cap = read_capture(work / "capture", verify="header")
    t0 = time.perf_counter()
    res = build_scene(cap, cfg.reconstruct, registry, scene_dir=work / "scene", preprocess_dir=work / "preprocess",
                      seed=cfg.seed)
    wall = time.perf_counter() - t0
    t = res.timings
    # The stage as a learning-free run waits for it: the whole wall time but the LangSplat lifting
    # (the steps' own timings miss what lies between them: loading, meta data).
    stage_lf = wall - t.get("lift_langsplat", 0.0)
    info = {"frames": len(res.views), "size": f"{res.views.width}x{res.views.height}",
            "gaussians": len(res.model), "iterations": res.fit.steps, "cpus": os.cpu_count(),
            "splatter": cfg.reconstruct.splatter.plugin}
    rows = [{"benchmark": "recon", "step": k, "seconds": round(float(v), 3), **info}
            for k, v in t.items()]
    lf, ls = t.get("lift_learning_free", float("nan")), t.get("lift_langsplat", float("nan"))
    rows.append({"benchmark": "recon", "step": "stage total (learning-free lifting)", "seconds": round(stage_lf, 3), **info})
    rows.append({"benchmark": "recon", "step": "LangSplat / learning-free lifting time", "seconds": None,
                 "ratio": round(ls / lf, 2) if lf == lf and lf > 0 else None,
                 "learning_free_renders": res.meta.lifting.get("learning_free_renders"), **info})
    rows.append({"benchmark": "recon", "step": "capture + preprocess (inputs, not part of the stage)",
                 "seconds": round(t_inputs, 3), **info})
    rows.append({"benchmark": "recon", "step": "build_scene wall time (both lifting modes)", "seconds": round(wall, 3), **info})
    if not json:  # with --json the bench command prints the rows
        print(f"reconstruct on the demo capture: {info['frames']} frames at {info['size']}, {info['gaussians']} Gaussians, "
              f"{info['iterations']} steps, splatter {info['splatter']}, {info['cpus']} CPUs")
        for r in rows:
            val = f"{r['seconds']:.2f} s" if r.get("seconds") is not None else f"x{r.get('ratio')}"
            print(f"  {r['step']:<52} {val}")
    return rows
