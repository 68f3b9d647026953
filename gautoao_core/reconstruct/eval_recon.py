"""Reconstruction quality on held-out frames (`gautoao eval recon`).

Every k-th used frame (positions 0, k, 2k, ... of the used frames) is held out; the Gaussians are
fitted on the others exactly as the reconstruct stage does (no lifting), the held-out views are
rendered at the fit resolution from their (unrefined) arm poses, and we report:

* ``psnr``: PSNR in dB over the pixels of the held-out masks (object + gripper), all views pooled,
  of the renders composited over the fit's static background (``reconstruct.fit.background.mode: static``; it is
  estimated from the training frames only, and only changes pixels the render leaves partly
  transparent, i.e. edges); ``psnr_over_black`` is the same for the bare renders;
* ``depth_abs_err_m``: mean |rendered expected depth - sensor depth| over masked pixels that have a
  depth reading, in metres;
* ``regions``: where the error of ``psnr`` lies. The mask's one-pixel rim (its pixels mix object
  and scene) is split by whether the static background is known there; for each region and the
  interior: pixel count, PSNR and share of the squared error;
* ``outside_rim``: pixel count and PSNR of the one-pixel ring just outside the masks, where the
  background is known. Its pixels mix object and scene too, but ``psnr`` does not count them, so
  this shows what a fit gives up there (e.g. one that makes everything outside the mask
  transparent).

Without a capture the demo default (the sim sunflower capture of ``presets/demo.yaml``) is built
first through the pipeline.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ..capture import read_capture
from ..errors import GautoaoError
from ..logs import get_logger
from .config import ReconstructConfig
from .data import used_indices
from .losses import masked_psnr
from .stage import correction_summary, fit_views, prepare_views
from .views import dilate_masks, render

log = get_logger("gautoao.eval.recon")  # tagged [eval], as `gautoao eval`


def error_regions(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray,
                  background_known: np.ndarray | None) -> dict[str, dict[str, float]]:
    """Split the masked squared error of ``pred`` (V, H, W, 3) against ``gt`` into the mask's
    interior and its one-pixel rim, the rim further by ``background_known`` (H, W) when given.
    Returns region -> {pixels, psnr (dB), error_share}; regions without pixels are left out."""
    import cv2

    m = mask.astype(bool)
    inner = np.stack([cv2.erode(f.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0 for f in m]) & m
    rim = m & ~inner
    se = ((np.clip(pred, 0, 1) - gt) ** 2).mean(-1)
    total = float(se[m].sum())
    parts = {"interior": inner}
    if background_known is None:
        parts["rim"] = rim
    else:
        parts["rim_over_background"] = rim & background_known[None]
        parts["rim_no_background"] = rim & ~background_known[None]
    out = {}
    for name, sel in parts.items():
        n = int(sel.sum())
        if n:
            mse = float(se[sel].mean())
            out[name] = {"pixels": n, "psnr": round(10 * np.log10(1.0 / max(mse, 1e-12)), 3),
                         "error_share": round(float(se[sel].sum()) / max(total, 1e-30), 4)}
    return out


def outside_rim(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray,
                background_known: np.ndarray | None) -> dict[str, float] | None:
    """{pixels, psnr (dB)} of ``pred`` (V, H, W, 3) against ``gt`` on the one-pixel ring outside
    each mask (V, H, W), where ``background_known`` (H, W) is true when given; None without pixels."""
    m = mask.astype(bool)
    ring = dilate_masks(m, 1) & ~m
    if background_known is not None:
        ring &= background_known[None]
    n = int(ring.sum())
    if not n:
        return None
    return {"pixels": n, "psnr": round(masked_psnr(pred, gt, ring), 3)}


def render_views(splatter: Any, model: Any, views: Any, shading: Any, R_W_C: np.ndarray | None,
                 background: Any) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per view of ``views``: (render over ``background``, render over black, depth), numpy, at the views'
    resolution. The background estimated from the training frames (static camera) completes the edge
    pixels; ``None``: over black."""
    for k in range(len(views)):
        out = render(splatter, model, views.T_E_C[k:k + 1], views.intrinsics.K, views.width, views.height,
                     shading=shading, R_W_C=R_W_C)
        black = out.colors.numpy()[0]
        pred = black if background is None else background.composite(black, out.alphas.numpy()[0])
        yield pred, black, out.depths.numpy()[0, ..., 0]


def evaluate_capture(capture_dir: Path, rc: ReconstructConfig, registry: Any, *, every: int = 8,
                     preprocess_dir: Path | None = None, seed: int = 0, work_dir: Path | None = None) -> dict[str, Any]:
    """Fit on all but every ``every``-th frame, score the held-out ones (module docstring)."""
    if every < 2:
        raise GautoaoError(f"--every must be at least 2 (got {every}): every k-th frame is held out")
    t0 = time.perf_counter()
    cap = read_capture(capture_dir, verify="header")
    indices = used_indices(cap, preprocess_dir)
    test = indices[::every]
    train = [i for i in indices if i not in set(test)]
    if not train or not test:
        raise GautoaoError(f"{capture_dir}: {len(indices)} usable frames are too few to hold out every {every}th")
    masks_dir = preprocess_dir / "masks" if preprocess_dir is not None else None
    views, _, _ = prepare_views(cap, train, rc, masks_dir=masks_dir)
    held, _, _ = prepare_views(cap, test, rc.model_copy(update={"poses": rc.poses.model_copy(update={"refine": "none"})}),
                               masks_dir=masks_dir)
    splatter = rc.splatter.create(registry)
    ckpt = None if work_dir is None else Path(work_dir) / "eval_recon_ckpt.pt"
    fit, _ = fit_views(views, rc, splatter, seed=seed, ckpt_path=ckpt, T_W_C=cap.T_W_C)
    if fit.camera_correction is not None:  # the learned extrinsic correction holds for every frame
        held.T_E_C = held.T_E_C @ fit.camera_correction
    per_frame = []
    preds, blacks, depth_err = [], [], []
    R_W_C = None if cap.T_W_C is None else cap.T_W_C[:3, :3]
    for k, (pred, black, d) in enumerate(render_views(splatter, fit.model, held, fit.shading, R_W_C, fit.background)):
        m = held.mask[k]
        dv = m & (held.depth[k] > 0)
        err = np.abs(d - held.depth[k])[dv]
        depth_err.append(err)
        preds.append(pred)
        blacks.append(black)
        per_frame.append({"name": held.names[k], "psnr": round(masked_psnr(pred, held.rgb[k], m), 3),
                          "depth_abs_err_m": round(float(err.mean()), 5) if err.size else None})
    pred_all = np.stack(preds)
    psnr = masked_psnr(pred_all, held.rgb, held.mask)
    errs = np.concatenate(depth_err)
    known = None if fit.background is None else fit.background.valid
    regions = error_regions(pred_all, held.rgb, held.mask, known)
    ring = outside_rim(pred_all, held.rgb, held.mask, known)
    return {"psnr": round(psnr, 3), "depth_abs_err_m": round(float(errs.mean()), 5) if errs.size else None,
            "psnr_over_black": round(masked_psnr(np.stack(blacks), held.rgb, held.mask), 3), "regions": regions,
            "outside_rim": ring,
            "background": "black" if fit.background is None else
            f"static (median of {fit.background.n_frames} training frames)",
            "capture": str(capture_dir), "every": every, "n_train": len(train), "n_test": len(test),
            "fit_size": [held.width, held.height], "n_gaussians": len(fit.model), "iterations": fit.steps,
            "splatter": rc.splatter.plugin,
            "camera_correction": correction_summary(fit.camera_correction), "seconds": round(time.perf_counter() - t0, 2), "per_frame": per_frame}


def build_demo_capture(out: Path, registry: Any, overrides: list[str] | None = None) -> tuple[Path, Any]:
    """Capture the demo default (sim sunflowers) into ``out`` with the pipeline; returns (capture dir, config)."""
    from ..config import load_config, preset_path
    from ..pipeline import run_pipeline

    cfg = load_config(preset_path(), list(overrides or []) + ["stages=[capture]"])
    cap_dir = Path(out) / "capture"
    if (cap_dir / "transforms.json").exists():
        log.info(f"using the demo capture already in {cap_dir}")
        return cap_dir, cfg
    ctx = run_pipeline(cfg, registry, out)
    return ctx.capture_dir, cfg
