"""Evaluation of part queries against ground-truth labels (LangSplat's 2D protocol + 3D IoU).

Protocol (docs/evaluation.md):

* Held-out views: every ``holdout_every``-th frame of the capture is withheld from reconstruction
  (marked unused in ``preprocess/frames.json`` before fitting) and used only for evaluation.
* Ground truth per (task, view): the pixels of ``labels/<frame>.png`` whose id is the task's part
  (``labels.json`` tasks give the part; synonyms resolve to the same id); boxes are its connected
  components.
* Relevancy maps are computed on renders, as LangSplat does: lifted CLIP features are rendered at
  the view and the relevancy of the part phrase is computed per pixel (canonical negatives).
  ``langsplat`` mode: one map per level, the level is chosen by peak relevancy; ``gautoao`` mode:
  the finest level rendered from the Gaussians of the two-stage object set only, min-max
  normalised over the object's pixels (:func:`normalise_inside`: the part is looked for inside the
  object, as the 3D query does), weighted by their rendered share of each pixel. Both modes
  composite the map over the empty background, whose relevancy is 0: a pixel's relevancy is its
  rendered coverage times that of its rendered feature (LangSplat's scenes cover every pixel; an object rendered alone does not, and unweighted, the
  faint fringe of its Gaussians would carry full relevancy). ``query.eval_sampling: point`` renders the
  maps point-sampled, as the labels are (:func:`map_splatter`).
* mIoU and localisation accuracy follow :func:`gautoao_core.query.relevancy.evaluate_view`
  (smoothing, min-max normalisation, threshold 0.7, argmax inside a GT box); both in percent.
* 3D IoU over Gaussians: each Gaussian gets the GT label its centre projects onto, by majority over
  the training views where it is visible (depth within ``visible_tol_m`` of the rendered depth);
  IoU between the predicted part set and the Gaussians labelled with the part.
* Part pose error (:mod:`.pose_error`): the query's ``T_E_O`` (as ``gautoao query`` returns it)
  against the Gaussians labelled with the part: centroid distance (mm) and the angle of the truth's
  most distinct principal axis (deg). The truth is those Gaussians rather than the mesh because it
  exists for every labelled capture, real ones included, and covers the surface the views saw.
* Classes: a capture's ``labels.json`` may name its ``class`` (the simulated library: touching,
  thin, tiny, separated); every summary is also given per class (:func:`summarise_classes`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..capture import Capture
from ..errors import GautoaoError
from ..geometry import raster_K
from ..truth import GroundTruthInfo
from .answer import SceneContext, run_query
from .config import QueryConfig
from .pose import PoseError, part_pose
from .pose_error import pose_error
from .relevancy import CANONICAL_NEGATIVES, evaluate_view, relevancy, scaled_kernel, scaled_majority_radius, summarise
from .virtual_view import render_channels

#: Corruption strengths of the simulated models: name -> multiplier.
STRENGTHS = {"ideal": 0.0, "default": 1.0, "doubled": 2.0}
#: Class of a capture whose labels.json names none.
UNCLASSED = "unclassed"


def held_out(n_frames: int, every: int) -> list[int]:
    """Indices withheld from fitting: one frame in every ``every``, starting at every // 2."""
    return list(range(every // 2, n_frames, every)) if every > 0 else []


def mark_held_out(preprocess_dir: Path, indices: list[int]) -> None:
    """Mark frames unused in frames.json so the reconstruct stage does not fit on them."""
    from ..preprocess.records import FramesIndex

    path = preprocess_dir / FramesIndex.FILE
    index = FramesIndex.read(path)
    for f in index.frames:
        if f.index in indices:
            f.used = False
            f.reason = "held out for evaluation"
    index.write(path)


def part_ids(truth: GroundTruthInfo, part: str) -> list[int]:
    """Label ids of ``part`` (name or synonym, plural-aware)."""
    from ..selection import Vocabulary

    parts = truth.part_names
    vocab = Vocabulary.build(list(parts.values()), truth.synonyms)
    canonical, _ = vocab.match(part)
    if canonical is None:
        raise GautoaoError(f"eval: part '{part}' is not one of the labelled parts {sorted(parts.values())}")
    return [k for k, v in parts.items() if v == canonical]


def _resize_labels(labels: np.ndarray, width: int, height: int) -> np.ndarray:
    import cv2

    return cv2.resize(labels, (width, height), interpolation=cv2.INTER_NEAREST_EXACT)


def normalise_inside(rel: np.ndarray, cover: np.ndarray, min_cover: float = 0.5) -> np.ndarray:
    """The GauTOAO part map of one view: relevancy min-max normalised over the object's pixels
    (``cover`` > ``min_cover``), then weighted by the coverage (empty background and the rest of the
    scene: 0). The part is looked for *inside the object*, as the 3D query does (it normalises
    the part relevancy over the object set), and as the report's heat maps show it.
    rel, cover: (H, W). Returns (H, W) in [0, 1]."""
    inside = cover > min_cover
    if not inside.any():
        return np.zeros_like(rel)
    lo, hi = float(rel[inside].min()), float(rel[inside].max())
    return np.clip((rel - lo) / max(hi - lo, 1e-12), 0, 1) * cover


def footprint_box(scene: Any, view: np.ndarray, Kr: np.ndarray, width: int, height: int,
                  keep: np.ndarray | None = None, sigmas: float = 4.0, margin_px: int = 2) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1), half-open: the pixels the Gaussians ``keep`` (default all) can reach in a view,
    their centres' projections grown by ``sigmas`` x their largest scale (+ ``margin_px``), clipped to the
    image; (0, 0, 0, 0) when none is in front of the camera. Kr: the rasteriser's K."""
    idx = np.arange(len(scene.means)) if keep is None else np.asarray(keep)
    pc = scene.means[idx] @ view[:3, :3].T + view[:3, 3]
    front = pc[:, 2] > 1e-3
    if not front.any():
        return 0, 0, 0, 0
    pc, z = pc[front], pc[front, 2]
    uv = pc[:, :2] / z[:, None] * np.diag(Kr)[:2] + Kr[:2, 2]
    r = sigmas * scene.scales[idx][front].max(1) * max(Kr[0, 0], Kr[1, 1]) / z + margin_px
    x0, y0 = np.floor((uv - r[:, None]).min(0)).astype(int)
    x1, y1 = np.ceil((uv + r[:, None]).max(0)).astype(int) + 1
    return max(x0, 0), max(y0, 0), min(x1, width), min(y1, height)


def render_in_box(sc: SceneContext, channels: np.ndarray, view: np.ndarray, Kr: np.ndarray,
                  keep: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(image (H, W, D), alpha (H, W)) of a view at the context's full size, rendered only inside
    :func:`footprint_box` of the Gaussians ``keep`` (the rest is empty: nothing there to render). The
    evaluation renders at the capture's own resolution, where a part one pixel wide still has its pixel,
    and the crop keeps that affordable when the object fills a small share of a large image."""
    x0, y0, x1, y1 = footprint_box(sc.scene, view, Kr, sc.width, sc.height, keep)
    img = np.zeros((sc.height, sc.width, channels.shape[1]), np.float32)
    alpha = np.zeros((sc.height, sc.width), np.float32)
    if x1 > x0 and y1 > y0:
        K = np.array(Kr, np.float64, copy=True)
        K[0, 2] -= x0
        K[1, 2] -= y0
        part, _, a = render_channels(sc.splatter, sc.scene, channels, view, K, x1 - x0, y1 - y0)
        img[y0:y1, x0:x1], alpha[y0:y1, x0:x1] = part, a
    return img, alpha


#: The rasteriser of ``query.eval_sampling: point``: the original 3DGS (a 0.3 px^2 low-pass, opacities as fitted).
def map_splatter(sc: SceneContext, registry: Any, ref: Any, sampling: str) -> Any:
    """The splatter the evaluation renders its relevancy maps with. ``area``: the scene's own (antialiased:
    a Gaussian's opacity is scaled by the share of the pixel-sized low-pass it fills, right for colour, which
    the camera integrates over the pixel). ``point``: the same low-pass without that scaling (classic), so a
    Gaussian thinner than a pixel keeps its opacity on the pixel it crosses; the labels are point samples
    (one ray per pixel centre), which give a part thinner than a pixel every pixel it crosses. A scene fitted
    classic, or a splatter without these options: its own."""
    from ..reconstruct.scene import rasterizer_of

    have = rasterizer_of(sc.splatter)
    if sampling == "area" or have is None or have.rasterize_mode == "classic":
        return sc.splatter
    return registry.create(ref.kind, ref.plugin, sc.splatter.options.model_copy(update={"rasterize_mode": "classic"}))


def gaussian_labels(sc: SceneContext, cap: Capture, views: list[int], tol_m: float = 0.01,
                    splatter: Any = None) -> np.ndarray:
    """GT label per Gaussian (-1 = never seen): majority over ``views`` of the label under its centre, where
    the render with ``splatter`` (default the scene's; :func:`map_splatter`) shows it there."""
    Kr = raster_K(sc.K)  # the splatter's pixel convention
    n = len(sc.scene)
    votes: dict[int, np.ndarray] = {}
    ones = np.ones((n, 1), np.float32)
    for i in views:
        lab = cap.load_labels(i)
        if lab is None:
            continue
        lab = _resize_labels(lab, sc.width, sc.height)
        view = np.linalg.inv(sc.T_E_C[i])
        _, depth, alpha = render_channels(splatter or sc.splatter, sc.scene, ones, view, Kr, sc.width, sc.height)
        pc = sc.scene.means @ view[:3, :3].T + view[:3, 3]
        z = pc[:, 2]
        ok = z > 1e-3
        uv = np.zeros((n, 2))
        uv[ok] = pc[ok, :2] / z[ok, None] * np.diag(Kr)[:2] + Kr[:2, 2]  # floor() below: pixel centres at +0.5
        u, v = np.floor(uv[:, 0]).astype(int), np.floor(uv[:, 1]).astype(int)
        ok &= (u >= 0) & (u < sc.width) & (v >= 0) & (v < sc.height)
        idx = np.flatnonzero(ok)
        vis = idx[(alpha[v[idx], u[idx]] > 0.5) & (np.abs(depth[v[idx], u[idx]] - z[idx]) < tol_m)]
        for g, lbl in zip(vis, lab[v[vis], u[vis]], strict=True):
            votes.setdefault(int(lbl), np.zeros(n, np.int32))[g] += 1
    if not votes:
        return np.full(n, -1)
    keys = sorted(votes)
    counts = np.stack([votes[k] for k in keys])
    out = np.array(keys)[counts.argmax(0)]
    out[counts.sum(0) == 0] = -1
    return out


@dataclass
class TaskEval:
    task: str
    part: str
    mode: str
    views: list[dict[str, Any]] = field(default_factory=list)
    iou3d: float = float("nan")
    #: part pose error (:mod:`.pose_error`): centroid (mm), most distinct axis (deg); NaN when undefined
    pose_mm: float = float("nan")
    pose_deg: float = float("nan")
    #: the capture's class (labels.json ``class``), for the per-class summaries
    part_class: str = UNCLASSED
    #: the answer's calibrated confidence: ``p`` and its ``features`` (query/confidence.py)
    confidence: dict[str, Any] = field(default_factory=dict)
    #: Gaussians the labels give to the part (-1: not labelled); 0 where views show it is a reconstruction failure
    truth_gaussians: int = -1


def evaluate_task(sc: SceneContext, cap: Capture, views: list[int], object_phrase: str, task: str, part: str,
                  cfg: QueryConfig, mode: str, g_labels: np.ndarray | None, map_splatter: Any = None) -> TaskEval:
    """Scores of one (task, mode) over the held-out ``views``; the maps rendered with ``map_splatter``
    (default: the scene's splatter; :func:`map_splatter`)."""
    Kr = raster_K(sc.K)  # the splatter's pixel convention
    ids = part_ids(cap.ground_truth or GroundTruthInfo(), part)
    res = run_query(sc, object_phrase, part, cfg, mode=mode)
    (q,), neg = sc.clip.embed_text([part]), sc.clip.embed_text(list(CANONICAL_NEGATIVES))
    if res.part_negatives is not None:  # the negatives the query itself used (GauTOAO: + the object's context)
        neg = res.part_negatives
    alt = res.part_alternatives
    kernel = scaled_kernel(sc.width)
    radius = scaled_majority_radius(sc.width)
    out = TaskEval(task, part, mode, confidence=dict(res.info.get("confidence") or {}))
    levels = ["subpart", "part", "whole"] if mode == "langsplat" else [res.level]
    msc = sc if map_splatter is None else dataclasses.replace(sc, splatter=map_splatter)
    for i in views:
        lab = cap.load_labels(i)
        if lab is None:
            continue
        gt = np.isin(_resize_labels(lab, sc.width, sc.height), ids)
        if not gt.any():
            continue  # the part is not visible in this view
        view = np.linalg.inv(sc.T_E_C[i])
        maps = []
        for lv in levels:
            feats = sc.scene.clip[lv]
            if mode == "gautoao":
                ind = np.zeros((len(sc.scene), 1), np.float32)
                ind[res.object_set] = 1
                f = np.zeros_like(feats)
                f[res.object_set] = feats[res.object_set]
                img, _ = render_in_box(msc, np.concatenate([f, ind], 1), view, Kr, keep=res.object_set)
                # coverage by the object set: outside it, and over the empty background, relevancy is 0
                maps.append(normalise_inside(relevancy(img[..., :-1], q, neg, alternatives=alt), np.clip(img[..., -1], 0, 1)))
            else:
                img, alpha = render_in_box(msc, feats, view, Kr)
                # composited over the empty background (relevancy 0): a faint Gaussian fringe carries
                # the full direction of its feature, so unweighted it would light up beyond the object
                maps.append(relevancy(img, q, neg) * np.clip(alpha, 0, 1))
        score = evaluate_view(np.stack(maps), gt, kernel=kernel, majority_radius=radius)
        out.views.append({"frame": cap.frames[i].name, "iou": score.iou, "hit": bool(score.hit),
                          "level": levels[score.iou_level]})
    if g_labels is not None:
        gt3 = np.isin(g_labels, ids)
        known = g_labels >= 0
        pred = np.zeros(len(sc.scene), bool)
        pred[res.part_set] = True
        pred &= known
        union = (pred | gt3).sum()
        out.iou3d = float((pred & gt3).sum() / union) if union else float("nan")
        out.truth_gaussians = int(gt3.sum())
        out.pose_mm, out.pose_deg = task_pose_error(sc, res.part_set, res.part_relevancy, gt3)
    return out


def task_pose_error(sc: SceneContext, part_set: np.ndarray, part_relevancy: np.ndarray, truth: np.ndarray
                    ) -> tuple[float, float]:
    """(mm, deg) of the part frame the query returns (:func:`.pose.part_pose`, as answering computes it)
    against the Gaussians in ``truth`` (N,) bool; NaN when either side has too few points."""
    if truth.sum() < 3:
        return float("nan"), float("nan")
    try:
        pose = part_pose(sc.scene.means[part_set].astype(np.float64), part_relevancy[part_set])
    except PoseError:
        return float("nan"), float("nan")
    err = pose_error(pose.T_E_O, sc.scene.means[truth].astype(np.float64))
    return err.centroid_mm, err.axis_deg


#: A part shown in at least this many held-out views with no Gaussian labelled as it is missing from the fit.
MISSING_MIN_VIEWS = 3


def missing_parts(rows: list[dict[str, Any]]) -> list[str]:
    """'object: part (V views)' for every part the held-out views show (in ``MISSING_MIN_VIEWS`` or more)
    but no Gaussian carries (``truth_gaussians`` 0): the reconstruction lost it, so no query can find it.
    rows: the evaluation's detail rows (one per object, strength, mode and task); each part once."""
    out: list[str] = []
    for r in rows:
        line = f"{r['object']}: {r['part']} ({len(r['views'])} views)"
        if r.get("truth_gaussians") == 0 and len(r["views"]) >= MISSING_MIN_VIEWS and line not in out:
            out.append(line)
    return out


def summarise_tasks(evals: list[TaskEval]) -> dict[str, float]:
    """mIoU / accuracy in percent over every view of every task, mean 3D IoU (percent), and the mean
    and worst part pose errors over the tasks where they are defined (pose_mm, pose_deg, *_max)."""
    from .relevancy import ViewScore

    scores = [ViewScore(v["iou"], v["hit"], 0, 0, [], 0.0, np.zeros(0), np.zeros(0)) for e in evals for v in e.views]
    s = summarise(scores)
    iou3 = [e.iou3d for e in evals if np.isfinite(e.iou3d)]
    s["iou3d"] = float(np.mean(iou3)) * 100 if iou3 else float("nan")
    for key in ("pose_mm", "pose_deg"):
        vals = [getattr(e, key) for e in evals if np.isfinite(getattr(e, key))]
        s[key] = float(np.mean(vals)) if vals else float("nan")
        s[key + "_max"] = float(np.max(vals)) if vals else float("nan")
    return s


def summarise_classes(evals: list[TaskEval]) -> dict[str, dict[str, float]]:
    """class -> :func:`summarise_tasks` over that class's tasks (classes in first-seen order)."""
    names = list(dict.fromkeys(e.part_class for e in evals))
    return {c: summarise_tasks([e for e in evals if e.part_class == c]) for c in names}


def summarise_modes(per: dict[str, dict[str, list[TaskEval]]]) -> dict[str, dict[str, dict[str, Any]]]:
    """per[mode][strength] = tasks -> summary[mode][strength] = totals + ``classes`` (per class)."""
    return {mode: {s: {**summarise_tasks(lst), "classes": summarise_classes(lst)} for s, lst in d.items()}
            for mode, d in per.items()}


#: The figures ``gautoao eval --json`` prints per (mode, strength) and per class.
JSON_KEYS = ("miou", "accuracy", "iou3d", "n", "pose_mm", "pose_deg", "pose_mm_max", "pose_deg_max")


def json_summary(summary: dict[str, dict[str, dict[str, Any]]]) -> dict[str, Any]:
    """The ``--json`` object: summary[mode][strength] reduced to :data:`JSON_KEYS`, with ``classes``."""
    pick = lambda v: {k: v[k] for k in JSON_KEYS if k in v}  # noqa: E731
    return {m: {s: {**pick(v), "classes": {c: pick(cv) for c, cv in v.get("classes", {}).items()}}
                for s, v in d.items()} for m, d in summary.items()}


# ----------------------------------------------------------------------------- drivers
def evaluate_run(run_dir: Path, cfg: Any, registry: Any, views: list[int], modes: tuple[str, ...] = ("gautoao", "langsplat"),
                 label_views: int = 8) -> dict[str, list[TaskEval]]:
    """Evaluate a built run folder (scene + capture with labels) on its labels.json tasks."""
    from ..capture import read_capture
    from .stage import scene_context

    cap_dir = Path(cfg.capture.input) if cfg.capture.input is not None else run_dir / "capture"
    cap = read_capture(cap_dir, verify="none")
    info = cap.ground_truth
    if info is None or not info.tasks:
        raise GautoaoError(f"{cap_dir}: no labels.json with tasks; eval needs ground-truth labels (see docs/capture-format.md)")
    # at the capture's own resolution (not the heat maps' width): a part a pixel wide keeps its pixel
    full = cfg.query.model_copy(update={"heatmap_width": cap.intrinsics.width})
    sc = scene_context(run_dir / "scene", cap_dir, registry, cfg.preprocess.clip, cfg.reconstruct.splatter, full)
    phrase = cfg.query.object or info.phrase
    if not phrase:
        raise GautoaoError(f"{cap_dir}: labels.json names no object; set query.object or add a description")
    part_class = info.klass or UNCLASSED
    train = [i for i in range(len(cap)) if i not in set(views)]
    pick = [train[k] for k in np.unique(np.linspace(0, len(train) - 1, min(label_views, len(train))).round().astype(int))]
    splat = map_splatter(sc, registry, cfg.reconstruct.splatter, cfg.query.eval_sampling)
    g_labels = gaussian_labels(sc, cap, pick, splatter=splat)
    out: dict[str, list[TaskEval]] = {m: [] for m in modes}
    for t in info.tasks:
        for m in modes:
            out[m].append(evaluate_task(sc, cap, views, phrase, t.task, t.part, cfg.query, m, g_labels, splat))
            out[m][-1].part_class = part_class
    return out


def build_and_evaluate(cfg_data: dict[str, Any], registry: Any, run_dir: Path, *,
                       holdout_every: int) -> dict[str, list[TaskEval]]:
    """Preprocess + reconstruct a capture (``cfg_data['capture']['input']``) with held-out views, then evaluate."""
    from ..capture import read_capture
    from ..config import load_config
    from ..pipeline import run_pipeline

    cfg = load_config(data={**cfg_data, "stages": ["preprocess"]})
    run_pipeline(cfg, registry, run_dir)
    if cfg.capture.input is None:
        raise GautoaoError("eval: capture.input must name the capture to evaluate")
    n = len(read_capture(Path(cfg.capture.input), verify="none"))
    views = held_out(n, holdout_every)
    mark_held_out(run_dir / "preprocess", views)
    cfg = load_config(data={**cfg_data, "stages": ["reconstruct"]})
    run_pipeline(cfg, registry, run_dir)
    from ..config import resolve

    resolve(cfg, registry, stages=["preprocess", "reconstruct", "query"])
    return evaluate_run(run_dir, cfg, registry, views)


def _strength_order(summary: dict[str, dict[str, Any]]) -> list[str]:
    return sorted({s for m in summary.values() for s in m}, key=lambda s: list(STRENGTHS).index(s) if s in STRENGTHS else 9)


def _cells(v: dict[str, Any], keys: tuple[str, ...]) -> list[str]:
    return [f"{v.get(k, float('nan')):.1f}" for k in keys]


def table_markdown(summary: dict[str, dict[str, dict[str, Any]]]) -> str:
    """summary[mode][strength] = {miou, accuracy, iou3d, n, pose_*, classes} -> Markdown: the totals,
    then (when the summaries carry ``classes``) one row per (mode, class) with the part pose errors."""
    strengths = _strength_order(summary)
    lines = ["| mode | " + " | ".join(f"{s} mIoU | {s} acc. | {s} 3D IoU" for s in strengths) + " |",
             "|---|" + "---|" * (3 * len(strengths))]
    for mode, per in summary.items():
        cells = [c for s in strengths for c in _cells(per.get(s, {}), ("miou", "accuracy", "iou3d"))]
        lines.append(f"| {mode} | " + " | ".join(cells) + " |")
    classes = list(dict.fromkeys(c for per in summary.values() for v in per.values() for c in v.get("classes", {})))
    if classes:
        keys = ("miou", "accuracy", "iou3d", "pose_mm", "pose_deg")
        lines += ["", "Per class (pose: mean part pose error over the tasks, centroid mm / axis deg):", "",
                  "| mode | class | " + " | ".join(f"{s} mIoU | {s} acc. | {s} 3D IoU | {s} pose mm | {s} pose deg"
                                                  for s in strengths) + " |",
                  "|---|---|" + "---|" * (len(keys) * len(strengths))]
        for mode, per in summary.items():
            for c in classes + ["all"]:
                cells = [x for s in strengths
                         for x in _cells(per.get(s, {}) if c == "all" else per.get(s, {}).get("classes", {}).get(c, {}), keys)]
                lines.append(f"| {mode} | {c} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
