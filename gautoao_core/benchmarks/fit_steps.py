"""`gautoao bench fit_steps`: fit steps against held-out PSNR and part-query mIoU (the steps curve).

For each object of the simulated evaluation world and each step count (``reconstruct.iterations``)
it runs the part-query evaluation of ``gautoao eval --strengths default --objects OBJ`` on the demo
preset (every 6th frame held out) and scores that same fit on its held-out frames:

* GauTOAO (two-stage) mIoU, localisation accuracy and 3D IoU of the evaluation;
* held-out PSNR (dB, over the held-out frames' capture masks, renders composited over the static
  background estimated from the fitted frames, as ``gautoao eval recon`` scores) and the number of
  Gaussians.

``gautoao eval recon`` holds out every 8th frame and fits on the capture's masks rather than the
preprocess stage's (which carry the simulated segmenter's errors), so its PSNR is not the same number. Each row carries the wall and process CPU seconds and the load average before and
after (on a shared machine timings are read by their CPU time); rows are appended to
``OUT/fit_steps.jsonl`` as they come, and a point whose evaluation is already in OUT is scored
again without refitting. The last rows give the mean over the objects per step count.
``--quick``: 160x120, 12 wrist angles (a smoke run).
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
    import json as json_mod

    from gautoao_core.errors import ConfigError

    steps = list(steps or DEFAULT_STEPS)
    if any(s < 1 for s in steps):
        raise ConfigError(f"--steps {steps}: every step count must be at least 1")
    work = Path(out or tempfile.mkdtemp(prefix="gautoao-bench-fit-steps-"))
    say = (lambda m: None) if json else (lambda m: print(m, flush=True))
    rows = []
    for obj in objects or DEFAULT_OBJECTS:  # object by object: each finished object is a whole curve
        for n in steps:
            r = measure(obj, n, work / f"steps-{n}" / obj, quick=quick)
            rows.append(r)
            with open(work / "fit_steps.jsonl", "a") as f:
                f.write(json_mod.dumps(r) + "\n")
            say(f"{r['object']:<14} {r['steps']:>5} steps: held-out PSNR {r['psnr']:.2f} dB, mIoU {r['miou']:.1f}, "
                f"acc. {r['accuracy']:.1f}, {r['gaussians']} Gaussians, {r['cpu_s']:.0f} CPU s")
    means = mean_rows(rows)
    for r in means:
        say(f"{'mean':<14} {r['steps']:>5} steps: held-out PSNR {r['psnr']:.2f} dB, mIoU {r['miou']:.1f}, "
            f"acc. {r['accuracy']:.1f}")
    return rows + means


def measure(obj: str, steps: int, work: Path, *, quick: bool = False, every: int = 6) -> dict[str, Any]:
    """One point of the curve: ``obj`` fitted for ``steps`` steps, queried and scored on held-out frames."""
    from gautoao_core.batch.config import base_data
    from gautoao_core.config import apply_overrides, load_config, resolve
    from gautoao_core.query.eval_runner import evaluate_parts
    from gautoao_core.registry import load_registry

    overrides = (QUICK if quick else []) + [f"reconstruct.iterations={steps}"]
    data = apply_overrides(base_data(None), overrides)
    load0 = os.getloadavg()
    wall0, cpu0 = time.perf_counter(), time.process_time()
    reused = (work / "eval.json").is_file()
    if reused:  # evaluated before (an interrupted curve): score it again, do not refit
        import json

        q = json.loads((work / "eval.json").read_text())["summary"]["gautoao"]["default"]
    else:
        q = evaluate_parts(data, work, objects=[obj], strengths=["default"], every=every,
                           overrides=overrides).summary["gautoao"]["default"]
    registry = load_registry()
    cfg = load_config(data=data)
    resolve(cfg, registry, stages=["reconstruct"])
    psnr, n = heldout_psnr(work / obj / "default", work / obj / "capture", cfg.reconstruct, registry, every)
    return {"benchmark": "fit_steps", "object": obj, "steps": steps, "psnr": round(psnr, 3), "gaussians": n,
            "miou": round(q["miou"], 2), "accuracy": round(q["accuracy"], 2), "iou3d": round(q["iou3d"], 2),
            "wall_s": round(time.perf_counter() - wall0, 1), "cpu_s": round(time.process_time() - cpu0, 1),
            "reused_fit": reused,
            "load_average": {"start": [round(x, 2) for x in load0], "end": [round(x, 2) for x in os.getloadavg()]}}


def heldout_psnr(run_dir: Path, capture_dir: Path, rc: Any, registry: Any, every: int) -> tuple[float, int]:
    """(masked PSNR in dB over the held-out frames, Gaussians) of the scene an evaluation fitted in
    ``run_dir``: renders at the fit resolution from the arm poses with the learned extrinsic
    correction, composited over the static background of the fitted frames."""
    import numpy as np

    from gautoao_core.capture import read_capture
    from gautoao_core.logs import detail
    from gautoao_core.query.evaluate import held_out
    from gautoao_core.reconstruct.background import StaticBackground
    from gautoao_core.reconstruct.eval_recon import render_views
    from gautoao_core.reconstruct.losses import masked_psnr
    from gautoao_core.reconstruct.scene import load_scene, splatter_for_scene
    from gautoao_core.reconstruct.stage import prepare_views

    cap = read_capture(capture_dir, verify="none")
    scene = load_scene(run_dir / "scene")
    meta = scene.meta
    as_fitted = rc.model_copy(update={"poses": rc.poses.model_copy(update={"refine": "none"})})
    masks = run_dir / "preprocess" / "masks"
    with detail():  # the views' loading lines are the fit's, not this benchmark's
        fitted, _, _ = prepare_views(cap, list(meta.frame_indices), as_fitted, masks_dir=masks)
        # scored on the capture's own masks, as `eval recon` scores (the preprocess masks carry its corruption)
        test, _, _ = prepare_views(cap, held_out(len(cap), every), as_fitted, masks_dir=None)
    correction = meta.correction()
    if correction is not None:
        test.T_E_C = test.T_E_C @ correction
    bc = rc.fit.background
    bg = StaticBackground.estimate(fitted.rgb, fitted.mask, bc.clearance_px, bc.min_frames,
                                   min_agreement=bc.min_agreement) if bc.mode == "static" else None
    splatter = splatter_for_scene(rc.splatter, registry, meta)
    R_W_C = None if cap.T_W_C is None else cap.T_W_C[:3, :3]
    over = bg if bg is not None and bg.static else None
    preds = [pred for pred, _, _ in render_views(splatter, scene.model, test, meta.shading, R_W_C, over)]
    return float(masked_psnr(np.stack(preds), test.rgb, test.mask)), len(scene.model)


def mean_rows(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per step count, the mean over the objects of PSNR, mIoU, accuracy and 3D IoU."""
    out = []
    for n in dict.fromkeys(r["steps"] for r in rows):
        sel = [r for r in rows if r["steps"] == n]
        mean = {k: round(sum(r[k] for r in sel) / len(sel), 2) for k in ("psnr", "miou", "accuracy", "iou3d")}
        out.append({"benchmark": "fit_steps", "object": "mean", "objects": [r["object"] for r in sel], "steps": n,
                    **mean, "cpu_s": round(sum(r["cpu_s"] for r in sel), 1)})
    return out
