"""Answering one (object, task): part selection, query, pose, and the files of a result folder.

``results/<task-slug>/`` gets ``result.json`` (object, task, part, T_E_O 4x4, T_W_O, grasp,
confidence, counts, timings, versions), ``part.ply`` (the scene's Gaussian centres, the part in
red), ``heatmap_<k>.png`` (part relevancy over the rendered colours at capture views).
"""

from __future__ import annotations

import re
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..capture import atomic_write_bytes, atomic_write_json, encode_png
from ..geometry import raster_K
from .config import QueryConfig
from .engine import QueryResult, QueryScene, query_gautoao, query_langsplat, render_channels, text_embeddings
from .gripper import ToolModel
from .pose import part_pose
from .relevancy import CANONICAL_NEGATIVES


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
    grasp: dict[str, Any] = field(default_factory=dict)
    vocabulary: list[str] = field(default_factory=list)
    synonyms: dict[str, list[str]] = field(default_factory=dict)
    description: str | None = None
    tasks: list[dict[str, Any]] = field(default_factory=list)
    versions: dict[str, str] = field(default_factory=dict)
    #: the gripper's geometry in E (the capture's tool model), or None
    tool: ToolModel | None = None


def run_query(sc: SceneContext, object_phrase: str, part: str, cfg: QueryConfig, mode: str | None = None) -> QueryResult:
    """The 3D query for a known part phrase."""
    mode = mode or cfg.mode
    (q_obj, q_part), neg = text_embeddings(sc.clip, [object_phrase, part], CANONICAL_NEGATIVES)
    if mode == "gautoao":
        return query_gautoao(sc.scene, sc.splatter, q_obj, q_part, neg, cfg.two_stage, tool=sc.tool)
    return query_langsplat(sc.scene, q_part, neg, cfg.two_stage)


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


def answer_task(sc: SceneContext, object_phrase: str, task: str, cfg: QueryConfig, selectors: Sequence[Any],
                out_dir: Path, *, forced_part: str | None = None, log_path: Path | None = None) -> dict[str, Any]:
    """Select the part, query it, compute its pose, and write the result folder. Returns result.json."""
    from ..selection import select_part

    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    if forced_part:
        part, source, raw = forced_part, "config", forced_part
    else:
        ans = select_part(selectors, object_phrase, task, sc.vocabulary or None, sc.synonyms or None, log_path)
        part, source, raw = ans.part, ans.source, ans.raw
    timings["select_s"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    res = run_query(sc, object_phrase, part, cfg)
    timings["query_s"] = time.perf_counter() - t1
    t2 = time.perf_counter()
    pts = sc.scene.means[res.part_set].astype(np.float64)
    pose = part_pose(pts, res.part_relevancy[res.part_set], sc.T_W_E)
    timings["pose_s"] = time.perf_counter() - t2
    out_dir.mkdir(parents=True, exist_ok=True)
    t3 = time.perf_counter()
    cols = np.full((len(sc.scene), 3), 150, np.uint8)
    cols[res.object_set] = (110, 150, 220)
    cols[res.part_set] = (230, 40, 30)
    write_points_ply(out_dir / "part.ply", sc.scene.means, cols)
    heat_files = []
    for k, img in enumerate(render_heatmaps(sc, res, cfg.heatmap_views)):
        name = f"heatmap_{k}.png"
        atomic_write_bytes(out_dir / name, encode_png(img))
        heat_files.append(name)
    timings["outputs_s"] = time.perf_counter() - t3
    result = {
        "object": object_phrase, "task": task, "part": part, "part_source": source, "part_raw": raw,
        "mode": res.mode, "level": res.level,
        "T_E_O": pose.T_E_O.tolist(), "T_W_O": None if pose.T_W_O is None else pose.T_W_O.tolist(),
        "grasp": sc.grasp, "extents_m": pose.extents.tolist(), "confidence": round(res.confidence, 4),
        "counts": {"gaussians": len(sc.scene), "object": int(len(res.object_set)), "part": int(len(res.part_set))},
        "timings_s": {k: round(v, 4) for k, v in timings.items()}, "versions": sc.versions,
        "query_info": res.info, "heatmaps": heat_files, "pose": pose.to_dict(),
    }
    atomic_write_json(out_dir / "result.json", result)
    return result
