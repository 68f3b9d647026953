"""The reconstruct stage: capture (+ preprocess output) -> Gaussians in E with lifted features.

Steps, each timed into meta.json: poses (T_E_C = inv(T_W_E) @ T_W_C, optional ICP refinement),
initialisation from fused masked depth, the RGB-D fit (checkpointed; ``--resume`` continues),
feature lifting (learning-free and/or LangSplat), and the scene files (:mod:`.scene`).
The pipeline calls :func:`run`; :func:`build_scene` is the same without a RunContext.
"""

from __future__ import annotations

import platform
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..capture import Capture, read_capture
from ..errors import GautoaoError
from ..geometry import ORTHONORMAL_TOL
from ..logs import get_logger
from .config import ReconstructConfig
from .data import Views, load_views, preprocess_frames, used_indices
from .gaussians import GaussianModel
from .init import fused_cloud
from .meta import FitRecord, SceneMeta
from .poses import PoseCorrection, correction_of, poses_from_capture, refine_icp
from .scene import CKPT_NAME, META_NAME, bytes_per_gaussian, feature_arrays, rasterizer_of, save_fit_history, save_scene
from .trainer import FitResult, Fitter, torch_threads

log = get_logger(__name__)


@dataclass
class BuildResult:
    """What a reconstruction produced (the scene files hold the same)."""

    model: GaussianModel
    views: Views
    fit: FitResult
    timings: dict[str, float] = field(default_factory=dict)
    corrections: list[PoseCorrection] = field(default_factory=list)
    features: dict[str, np.ndarray] = field(default_factory=dict)
    meta: SceneMeta = field(default_factory=SceneMeta)


def prepare_views(cap: Capture, indices: list[int], rc: ReconstructConfig, *, masks_dir: Path | None) -> tuple[Views, list[PoseCorrection], float]:
    """Load the frames at fit resolution with their poses (refined if configured). Returns
    (views, corrections, seconds spent on poses)."""
    t0 = time.perf_counter()
    T = poses_from_capture(cap, indices)
    views = load_views(cap, indices, masks_dir=masks_dir, downscale=rc.fit.downscale, T_E_C=T)
    corrections: list[PoseCorrection] = []
    if rc.poses.refine == "icp":
        T_ref, corrections = refine_icp(views, T, rc.poses)
        views.T_E_C = T_ref
        moved = [c for c in corrections if c.accepted]
        if moved:
            log.info(f"ICP pose refinement: median correction "
                     f"{np.median([c.translation_mm for c in moved]):.2f} mm / {np.median([c.rotation_deg for c in moved]):.3f} deg, "
                     f"max {max(c.translation_mm for c in moved):.2f} mm; {len(corrections) - len(moved)} frames kept their arm pose")
    return views, corrections, time.perf_counter() - t0


def fit_views(views: Views, rc: ReconstructConfig, splatter: Any, *, seed: int = 0, ckpt_path: Path | None = None,
              resume: bool = False, T_W_C: np.ndarray | None = None) -> tuple[FitResult, float]:
    """Initialise from depth and fit. Returns (fit result, seconds spent on initialisation)."""
    t0 = time.perf_counter()
    cloud = fused_cloud(views, max_points=rc.fit.init_max_points, thin=rc.fit.init_thin)
    init = GaussianModel.from_cloud(cloud, rc.fit.init_opacity, rc.fit.sh_degree)
    t_init = time.perf_counter() - t0
    thin = f", {cloud.n_thin} on thin structures" if rc.fit.init_thin else ""
    log.info(f"init: {cloud.n_raw} masked depth points -> {len(init)} Gaussians (voxel {cloud.voxel * 1000:.1f} mm, "
             f"extent {cloud.extent:.3f} m{thin})")
    fitter = Fitter(views, splatter, rc, init, cloud.extent, seed=seed, ckpt_path=ckpt_path,
                    R_W_C=None if T_W_C is None else np.asarray(T_W_C)[:3, :3])
    return fitter.run(resume=resume), t_init


def correction_summary(T: np.ndarray | None) -> dict[str, float] | None:
    """Size of an extrinsic correction: translation (mm) and rotation angle (degrees)."""
    if T is None:
        return None
    mm, deg = correction_of(np.eye(4), T)
    return {"translation_mm": round(mm, 3), "rotation_deg": round(deg, 4)}


def _versions(splatter_ref: Any) -> dict[str, str]:
    import torch

    from .. import __version__

    return {"gautoao": __version__, "python": platform.python_version(), "numpy": np.__version__,
            "torch": torch.__version__, "splatter": str(getattr(splatter_ref, "plugin", ""))}


def build_scene(cap: Capture, rc: ReconstructConfig, registry: Any, *, scene_dir: Path, preprocess_dir: Path | None,
                seed: int = 0, resume: bool = False, config: dict[str, Any] | None = None) -> BuildResult:
    """The whole stage on a capture: poses, init, fit, lifting, scene files in ``scene_dir``."""
    timings: dict[str, float] = {}
    if cap.pose_correction > 0:
        log.info(f"capture poses re-orthonormalised (float-precision data): largest entry change "
                 f"{cap.pose_correction:.2e} (accepted up to rigidity error {ORTHONORMAL_TOL:g})")
    pre_meta = preprocess_frames(preprocess_dir)
    indices = used_indices(cap, preprocess_dir)
    masks_dir = preprocess_dir / "masks" if preprocess_dir is not None else None
    views, corrections, timings["poses"] = prepare_views(cap, indices, rc, masks_dir=masks_dir)
    splatter = rc.splatter.create(registry)
    t0 = time.perf_counter()
    fit, timings["init"] = fit_views(views, rc, splatter, seed=seed, ckpt_path=Path(scene_dir) / CKPT_NAME,
                                     resume=resume, T_W_C=cap.T_W_C)
    # the fit's own setup (background estimate, optimiser) counts too, not only its steps
    timings["fit"] = round(time.perf_counter() - t0 - timings["init"], 3)
    model = fit.model
    if fit.camera_correction is not None:
        views.T_E_C = views.T_E_C @ fit.camera_correction
        c = correction_summary(fit.camera_correction) or {}
        log.info(f"extrinsic correction: {c['translation_mm']:.2f} mm, {c['rotation_deg']:.3f} deg")
    features: dict[str, np.ndarray] = {}
    weights: dict[str, np.ndarray] = {}
    langsplat = None
    lift_info: dict[str, Any] = {"mode": rc.lift.mode, "storage": rc.lift.storage}
    if rc.lift.mode != "none" and pre_meta is None:
        log.info("no preprocess output (RUN/preprocess/frames.json): the scene is saved without features")
        lift_info["mode"] = "none"
    elif rc.lift.mode != "none" and preprocess_dir is not None:  # pre_meta is None without it
        with torch_threads(rc.fit.torch_threads):
            features, weights, langsplat = _lift_all(splatter, model, views, cap, rc, preprocess_dir, timings,
                                                     lift_info, seed)
    arrays = feature_arrays(features, weights, storage=rc.lift.storage, pca_dim=rc.lift.pca_dim,
                            langsplat=langsplat) if (features or langsplat) else None
    if arrays is not None:
        bpg = bytes_per_gaussian(arrays, len(model))
        bpg["ply"] += 12.0 * np.asarray(model.sh_rest).shape[1]  # f_rest_* floats
        lift_info["bytes_per_gaussian"] = {k: round(v, 1) for k, v in bpg.items()}
        lift_info["mb_at_100k_gaussians"] = round((bpg["ply"] + bpg["features"]) * 100_000 / 1e6 + bpg["shared_bytes"] / 1e6, 1)
    excluded = [{"index": f.index, "name": f.name, "reason": f.reason}
                for f in (pre_meta.frames if pre_meta is not None else []) if not f.used]
    intr = cap.intrinsics
    meta = SceneMeta(
        frame=_frame_label(cap),
        pose_source=None if cap.pose_source is None else {k: cap.pose_source.get(k) for k in ("estimator", "source_capture")}
        | {"frame": (cap.pose_source.get("report") or {}).get("frame")},
        n_gaussians=len(model), extent_m=round(fit.extent, 5),
        capture=str(cap.root), frames_used=views.names, frame_indices=views.indices,
        frames_excluded=excluded, T_E_C=views.T_E_C.tolist(),
        pose_refinement={"method": rc.poses.refine, "corrections": [c.as_dict() for c in corrections]},
        pose_orthonormalisation={"largest_correction": cap.pose_correction, "tolerance": ORTHONORMAL_TOL},
        intrinsics=intr,
        fit_size=[views.width, views.height], ground_truth=cap.ground_truth, shading=fit.shading,
        rasterizer=rasterizer_of(splatter),
        T_W_C=None if cap.T_W_C is None else cap.T_W_C.tolist(),
        camera_correction=None if fit.camera_correction is None else fit.camera_correction.tolist(),
        camera_correction_summary=correction_summary(fit.camera_correction),
        fit=FitRecord(steps=fit.steps, history=fit.history[-5:], densify=fit.densify_log),
        lifting=lift_info, config=config if config is not None else rc.model_dump(mode="json"),
        versions=_versions(rc.splatter), timings_s={k: round(v, 3) for k, v in timings.items()},
    )
    t0 = time.perf_counter()
    sizes = save_scene(scene_dir, model, arrays, meta)
    save_fit_history(scene_dir, fit.history, fit.densify_log)
    timings["save"] = round(time.perf_counter() - t0, 3)
    meta = meta.model_copy(update={"files_bytes": sizes, "timings_s": timings})
    meta.write(Path(scene_dir) / META_NAME)
    log.info(f"scene: {len(model)} Gaussians, files {', '.join(f'{k} {v / 1e6:.1f} MB' for k, v in sizes.items())}")
    return BuildResult(model, views, fit, timings, corrections, features, meta)


def _lift_all(splatter: Any, model: GaussianModel, views: Views, cap: Capture, rc: ReconstructConfig,
              preprocess_dir: Path, timings: dict[str, float], lift_info: dict[str, Any],
              seed: int) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], Any]:
    """Learning-free and/or LangSplat lifting as configured; fills ``timings`` and ``lift_info``."""
    from .lift import lift_inputs, lift_langsplat, lift_learning_free

    features: dict[str, np.ndarray] = {}
    weights: dict[str, np.ndarray] = {}
    langsplat = None
    t0 = time.perf_counter()
    inputs = lift_inputs(preprocess_dir, views.names, views.T_E_C, cap.intrinsics, views.mask)
    timings["lift_inputs"] = round(time.perf_counter() - t0, 3)  # reading the 2D features, shared by both modes
    sets = inputs.features[0].sets()
    crop, margin = rc.fit.crop, rc.fit.crop_margin
    if rc.lift.mode in ("learning-free", "both"):
        lf = lift_learning_free(splatter, model, inputs, sets, crop=crop, margin=margin)
        features, weights = lf.features, lf.weights
        timings["lift_learning_free"] = round(lf.seconds, 3)
        lift_info["learning_free_renders"] = lf.renders
    if rc.lift.mode in ("langsplat", "both"):
        if rc.lift.mode == "langsplat":  # DINO still comes from the learning-free lift
            dino = [s for s in sets if s == "dino"]
            if dino:
                lf = lift_learning_free(splatter, model, inputs, dino, crop=crop, margin=margin)
                features, weights = lf.features, lf.weights
                timings["lift_dino"] = round(lf.seconds, 3)
        langsplat = lift_langsplat(splatter, model, inputs, rc.lift, seed=seed, crop=crop, margin=margin)
        timings["lift_langsplat"] = round(langsplat.seconds, 3)
        lift_info["langsplat_autoencoder_cosine"] = round(langsplat.ae_cosine, 4)
    lift_info["feature_size"] = [inputs.intrinsics.width, inputs.intrinsics.height]
    lift_info["sets"] = sorted(features) + ([f"langsplat_clip_{lv}" for lv in langsplat.levels] if langsplat else [])
    return features, weights, langsplat


def _frame_label(cap: Capture) -> str:
    """What the scene's frame is: E, or the object frame of a pose estimator (captures without an arm)."""
    if cap.pose_source is None:
        return "E (end-effector); camera axes OpenCV"
    return (f"object frame of pose estimator {cap.pose_source.get('estimator', '?')} (not the end-effector frame); "
            "camera axes OpenCV")


def run(ctx: Any) -> BuildResult:
    """Pipeline entry point (``gautoao_core.reconstruct.stage:run``)."""
    from ..config import to_dict

    rc: ReconstructConfig = ctx.cfg.reconstruct
    if not (ctx.capture_dir / "transforms.json").exists():
        raise GautoaoError(f"{ctx.capture_dir}: no capture to reconstruct; run the capture stage or set capture.input")
    cap = read_capture(ctx.capture_dir, verify="header")
    pre = ctx.preprocess_dir if (ctx.preprocess_dir / "frames.json").exists() else None
    cfg_dict = to_dict(ctx.cfg).get("reconstruct")
    return build_scene(cap, rc, ctx.registry, scene_dir=ctx.scene_dir, preprocess_dir=pre, seed=ctx.cfg.seed,
                       resume=ctx.resume, config=cfg_dict)
