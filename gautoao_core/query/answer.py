"""The 3D query of one (object, part) on a loaded scene, and the files of a result folder
(:class:`gautoao_core.api.Scene` selects the part, calls :func:`run_query`, computes the pose).

``results/<task-slug>/`` gets ``result.json`` (:class:`~.result.ResultRecord`: object, task, part,
T_E_O 4x4, T_W_O, confidence (calibrated,
:mod:`.confidence`), counts, timings, source, versions), ``part.ply`` (the scene's Gaussian centres, the part in
red), ``heatmap_<k>.png`` (part relevancy over the rendered colours at capture views).
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..capture import atomic_write_bytes, encode_png
from ..geometry import raster_K
from .confidence import confidence_features, score
from .config import QueryConfig
from .engine import QueryResult, QueryScene, query_gautoao, query_langsplat, text_embeddings
from .gripper import ToolModel
from .relevancy import CANONICAL_NEGATIVES
from .result import RESULT_FILE, AnswerSource, ResultRecord
from .support import SupportViews
from .virtual_view import render_channels

#: part.ply's colours: the part's Gaussians, the rest of the object's, the others' (``gautoao export --part`` reads them).
PART_RGB, OBJECT_RGB, OTHER_RGB = (230, 40, 30), (110, 150, 220), (150, 150, 150)


def slug(text: str) -> str:
    s = re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")
    return s[:60] or "task"


@dataclass
class SceneContext:
    """A loaded scene with what answering needs around it."""

    scene: QueryScene
    splatter: Any
    clip: Any
    T_E_C: np.ndarray            # (V, 4, 4) capture views
    K: np.ndarray                # 3x3 at (width, height)
    width: int
    height: int
    T_W_E: np.ndarray | None     # current arm pose (last capture frame) for T_W_O
    #: the capture the views come from (result.json ``source``)
    source: AnswerSource = field(default_factory=lambda: AnswerSource(path=None, frames=0))
    vocabulary: list[str] = field(default_factory=list)
    synonyms: dict[str, list[str]] = field(default_factory=dict)
    description: str | None = None
    tasks: list[dict[str, Any]] = field(default_factory=list)
    versions: dict[str, str] = field(default_factory=dict)
    #: the gripper's geometry in E (the capture's tool model), or None
    tool: ToolModel | None = None
    #: indices into ``T_E_C`` of the views the scene was fitted on (None: all of them); the confidence's view coverage
    fit_views: list[int] | None = None
    #: the fitted views at the capture's resolution, where a part's pieces are judged (query/support.py), or None
    support: SupportViews | None = None


def other_parts(sc: SceneContext, part: str) -> list[str]:
    """The object's known parts other than ``part`` (its canonical name and synonyms resolved through
    the scene's vocabulary); empty without a vocabulary or when ``part`` is not one of its parts."""
    from ..selection import Vocabulary

    vocab = Vocabulary.build(sc.vocabulary, sc.synonyms)
    canonical, _ = vocab.match(part) if vocab else (None, "")
    return [p for p in vocab.canonical if p != canonical] if canonical is not None else []


def run_query(sc: SceneContext, object_phrase: str, part: str, cfg: QueryConfig, mode: str | None = None) -> QueryResult:
    """The 3D query for a known part phrase, with its calibrated confidence (:mod:`.confidence`) in
    ``info["confidence"]`` (the features and the probability ``p``)."""
    mode = mode or cfg.mode
    others = other_parts(sc, part) if mode == "gautoao" else []
    emb, neg = text_embeddings(sc.clip, [object_phrase, part, *others], CANONICAL_NEGATIVES)
    emb, neg = sc.scene.text(emb), sc.scene.text(neg)
    q_obj, q_part = emb[0], emb[1]
    if mode == "gautoao":
        res = query_gautoao(sc.scene, sc.splatter, q_obj, q_part, neg, cfg.two_stage, tool=sc.tool,
                            q_others=emb[2:], support=sc.support)
    else:
        res = query_langsplat(sc.scene, q_part, neg, cfg.two_stage)
    features = confidence_features(sc, res, object_phrase, part)
    res.similarities.clear()  # a few MB per level: not kept with the answer
    res.info["confidence"] = {"p": round(score(features, res.mode), 4), "features": {k: round(v, 5) for k, v in features.items()}}
    return res


def heat_colours(values: np.ndarray) -> np.ndarray:
    """(..., ) in [0, 1] -> (..., 3) uint8 with OpenCV's TURBO colour map."""
    import cv2

    v = np.clip(values, 0, 1)
    img = cv2.applyColorMap((v * 255).astype(np.uint8).reshape(-1, 1), cv2.COLORMAP_TURBO).reshape(v.shape + (3,))
    return img[..., ::-1]


def render_heatmaps(sc: SceneContext, res: QueryResult, views: int) -> list[np.ndarray]:
    """RGB renders of ``views`` capture poses with the part relevancy blended over them."""
    if views <= 0 or len(sc.T_E_C) == 0:
        return []
    picks = np.unique(np.linspace(0, len(sc.T_E_C) - 1, views).round().astype(int))
    rel = np.zeros(len(sc.scene), np.float32)
    r = res.part_relevancy[res.object_set]
    if len(r):
        lo, hi = float(r.min()), float(r.max())
        rel[res.object_set] = (r - lo) / (hi - lo) if hi > lo else 1.0
    member = np.zeros((len(sc.scene), 1), np.float32)
    member[res.object_set] = 1
    chans = np.concatenate([sc.scene.rgb, rel[:, None], member], axis=1).astype(np.float32)
    out = []
    for i in picks:
        view = np.linalg.inv(sc.T_E_C[i])
        img, _, alpha = render_channels(sc.splatter, sc.scene, chans, view, raster_K(sc.K), sc.width, sc.height)
        rgb = np.clip(img[..., :3], 0, 1)
        heat = heat_colours(img[..., 3] / np.maximum(img[..., 4], 1e-6)).astype(np.float32) / 255
        a = (np.clip(img[..., 4], 0, 1) * 0.6)[..., None]  # heat only over the object set; the rest shows its colour
        out.append((np.clip(rgb * (1 - a) + heat * a, 0, 1) * 255).astype(np.uint8))
    return out


def write_points_ply(path: Path, points: np.ndarray, colours: np.ndarray) -> None:
    """Binary little-endian PLY of coloured points (opens in MeshLab, CloudCompare, open3d)."""
    n = len(points)
    header = ("ply\nformat binary_little_endian 1.0\n"
              f"element vertex {n}\nproperty float x\nproperty float y\nproperty float z\n"
              "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n").encode()
    rec = np.zeros(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"), ("g", "u1"), ("b", "u1")])
    rec["x"], rec["y"], rec["z"] = points[:, 0], points[:, 1], points[:, 2]
    rec["r"], rec["g"], rec["b"] = colours[:, 0], colours[:, 1], colours[:, 2]
    atomic_write_bytes(path, header + rec.tobytes())


def write_result(sc: SceneContext, res: QueryResult, result: ResultRecord, out_dir: Path, heatmap_views: int
                 ) -> ResultRecord:
    """Write a result folder (part.ply, heatmap_<k>.png, result.json) under ``out_dir``; returns
    ``result`` with the heat-map file names and the time the outputs took added."""
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    cols = np.full((len(sc.scene), 3), OTHER_RGB, np.uint8)
    cols[res.object_set] = OBJECT_RGB
    cols[res.part_set] = PART_RGB
    write_points_ply(out_dir / "part.ply", sc.scene.means, cols)
    heat_files = []
    for k, img in enumerate(render_heatmaps(sc, res, heatmap_views)):
        name = f"heatmap_{k}.png"
        atomic_write_bytes(out_dir / name, encode_png(img))
        heat_files.append(name)
    timings = {**result.timings_s, "outputs_s": round(time.perf_counter() - t0, 4)}
    result = result.model_copy(update={"heatmaps": heat_files, "timings_s": timings})
    result.write(out_dir / RESULT_FILE)
    return result
