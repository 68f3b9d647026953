"""The query stage (answers every configured task through :class:`gautoao_core.api.Scene`, writes
results/ and report.html) and the loader of a built scene for queries."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..cachefile import StaleCache, read_cache
from ..capture import read_capture
from ..errors import GautoaoError
from ..logs import get_logger
from ..preprocess.io import load_frames_index
from ..preprocess.records import FramesIndex
from ..reconstruct.meta import SceneMeta
from ..truth import GroundTruthInfo
from .answer import SceneContext, slug
from .config import QueryConfig
from .engine import QueryScene
from .report import write_report
from .result import AnswerSource, ResultRecord

GRAPH_FILE = "knn_graph.npz"
log = get_logger(__name__)


def cached_graph(scene: QueryScene, scene_dir: Path, k: int, radius: float) -> None:
    """Load the kNN graph of ``scene`` from ``scene_dir`` (or build and save it), so repeated queries
    on a built scene skip the neighbour search. The file is keyed by the means and (k, radius); a
    damaged one is rebuilt (:mod:`gautoao_core.cachefile`)."""
    import hashlib
    import io

    from scipy.sparse import load_npz, save_npz

    from ..capture import atomic_write_bytes

    key = hashlib.sha256(scene.means.tobytes() + f"{k}/{radius}".encode()).hexdigest()[:32]
    path = scene_dir / GRAPH_FILE
    tag = scene_dir / (GRAPH_FILE + ".key")
    n = len(scene.means)

    def cached(p: Path) -> Any:
        if not tag.exists() or tag.read_text().strip() != key:
            return None
        with open(p, "rb") as f:  # scipy reads it with allow_pickle=False
            g = load_npz(f).tocsr()
        if g.shape != (n, n):
            raise StaleCache(f"a graph of shape {g.shape} for {n} Gaussians")
        g.check_format(full_check=True)  # indices in range, sorted pointers: ValueError otherwise
        return g

    g = read_cache(path, cached)
    if g is not None:
        scene.graphs[(int(k), float(radius))] = g
        return
    g = scene.graph(k, radius)
    buf = io.BytesIO()
    save_npz(buf, g)
    try:
        atomic_write_bytes(path, buf.getvalue(), durable=False)
        atomic_write_bytes(tag, key.encode(), durable=False)
    except OSError:  # a read-only scene folder: the graph stays in memory only
        pass


def load_query_scene(scene_dir: Path) -> tuple[QueryScene, SceneMeta]:
    """The reconstruct stage's scene files as a QueryScene (+ their metadata)."""
    from ..reconstruct.scene import load_scene

    s = load_scene(scene_dir)
    m = s.model
    feats = s.features
    clip = {lv: np.asarray(feats[f"clip_{lv}"], np.float32) for lv in ("subpart", "part", "whole") if f"clip_{lv}" in feats}
    if not clip or "dino" not in feats:
        raise GautoaoError(f"{scene_dir}: the scene has no lifted features (clip_*, dino); rebuild it with "
                           "reconstruct.lift.mode: learning-free (or langsplat)")
    q = QueryScene(means=m.means, quats=m.quats, scales=np.exp(m.log_scales).astype(np.float32),
                   opacities=(1 / (1 + np.exp(-m.logit_opacities))).astype(np.float32),
                   rgb=np.clip(0.5 + 0.28209479177387814 * m.sh0, 0, 1).astype(np.float32),
                   clip=clip, dino=np.asarray(feats["dino"], np.float32))
    return q, s.meta


def scene_context(scene_dir: Path, capture_dir: Path | None, registry: Any, clip_ref: Any, splatter_ref: Any,
                  cfg: QueryConfig) -> SceneContext:
    from .. import __version__
    from ..geometry import raster_K
    from ..reconstruct.scene import splatter_for_scene
    from .gripper import tool_from_sidecar
    from .support import support_views

    scene, meta = load_query_scene(scene_dir)
    cached_graph(scene, scene_dir, cfg.two_stage.knn, cfg.two_stage.fill_radius_m)
    cap = read_capture(capture_dir, verify="none") if capture_dir is not None and capture_dir.exists() else None
    if cap is not None:  # every capture frame (held-out ones too), with the fit's extrinsic correction
        T_E_C = cap.poses()
        correction = meta.correction()
        if correction is not None:
            T_E_C = T_E_C @ correction
    else:
        T_E_C = np.asarray(meta.T_E_C) if meta.T_E_C else np.eye(4)[None]
    if cap is not None:
        intr = cap.intrinsics
    elif meta.intrinsics is not None:
        intr = meta.intrinsics
    else:
        raise GautoaoError(f"{scene_dir / SceneMeta.FILE}: no intrinsics and no capture to take them from; "
                           "re-run the reconstruct stage or keep the run's capture folder")
    width = min(cfg.heatmap_width, intr.width)
    height = int(round(intr.height * width / intr.width))
    K = intr.scaled(width, height).K
    info = (cap.ground_truth if cap is not None else None) or meta.ground_truth or GroundTruthInfo()  # none: a real capture
    vocab = list(info.part_names.values())
    syn = {k: list(v) for k, v in info.synonyms.items()}
    T_W_E = cap.frames[-1].T_W_E if cap is not None else None
    source = AnswerSource(path=str(capture_dir) if capture_dir else None, frames=len(T_E_C), T_E_object=info.grasp)
    return SceneContext(scene=scene, splatter=splatter_for_scene(splatter_ref, registry, meta), clip=clip_ref.create(registry),
                        T_E_C=T_E_C, K=K, width=width, height=height, T_W_E=T_W_E, source=source,
                        vocabulary=vocab, synonyms=syn, description=info.phrase,
                        tasks=[t.model_dump() for t in info.tasks],
                        tool=tool_from_sidecar(cap.sidecar) if cap is not None else None,
                        fit_views=(meta.frame_indices or None) if cap is not None else None,
                        support=support_views(T_E_C, meta.frame_indices or None, raster_K(intr.K), intr.width,
                                              intr.height, cfg.two_stage.support_max_views) if cap is not None else None,
                        versions={"gautoao": __version__, "scene": meta.versions.get("gautoao", "")})


def run(ctx: Any) -> list[ResultRecord]:
    """Pipeline entry point."""
    from ..api import Scene, load_context

    scene = Scene.from_context(load_context(ctx, ctx.scene_dir), ctx.cfg, ctx.registry, run_dir=ctx.run_dir,
                               capture_dir=ctx.capture_dir)
    # result.json's T_W_O is for the arm pose of the capture's last frame (the arm has not moved since)
    results = scene.answer_tasks(T_W_E=scene.capture_T_W_E, out=ctx.run_dir)
    views = []
    cap_dir = ctx.capture_dir
    if cap_dir.exists():
        imgs = sorted((cap_dir / "images").glob("*.png"))
        views = [imgs[i] for i in np.unique(np.linspace(0, len(imgs) - 1, min(4, len(imgs))).round().astype(int))] if imgs else []
    pre = ""
    if (ctx.preprocess_dir / FramesIndex.FILE).exists():
        index = load_frames_index(ctx.preprocess_dir)
        pre = f"{len(index.used())} of {len(index.frames)} frames used after the depth-coverage filter."
    path = write_report(ctx.run_dir, results, [ctx.results_dir / slug(r.task) for r in results],
                        capture_views=views, preprocess_summary=pre)
    log.info(f"report: {path}")
    return results
