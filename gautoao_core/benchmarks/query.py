"""Query time on a 100k-Gaussian scene (the LLM call aside): `gautoao bench query`.

The scene is synthetic (a stand-in, named as one): N Gaussians on a rod-and-gripper shape with
512-d CLIP features at three levels and 64-d DINO features, built from concept vectors plus noise
(as tests/query/test_engine.py does at small size). The timing covers what `gautoao query` does
per task once the scene is loaded: both relevancy passes, the virtual-view render, the flood
fill, the part selection and the part pose. The kNN graph depends only on the Gaussians' centres:
it is built once per scene (timed on its own row) and cached beside the scene files.
"""

from __future__ import annotations

import os
import time

import numpy as np


def synthetic_scene(n: int = 100_000, clip_dim: int = 512, dino_dim: int = 64, seed: int = 0):
    """A QueryScene stand-in with a rod (object, two parts) and a gripper block, in metres."""
    from gautoao_core.query.engine import QueryScene

    rng = np.random.default_rng(seed)
    n_rod = int(n * 0.6)
    rod = np.stack([rng.normal(0, 0.006, n_rod), rng.normal(0, 0.006, n_rod), rng.uniform(0.03, 0.25, n_rod)], 1)
    m = n - n_rod
    grip = np.stack([rng.uniform(-0.04, 0.04, m), rng.uniform(-0.015, 0.015, m), rng.uniform(-0.03, 0.03, m)], 1)
    means = np.concatenate([rod, grip]).astype(np.float32)
    concepts = rng.normal(size=(5, clip_dim)).astype(np.float32)
    is_rod = np.arange(n) < n_rod
    is_tip = is_rod & (means[:, 2] > 0.14)
    base = np.where(is_rod[:, None], concepts[0], concepts[3])
    sub = np.where(is_tip[:, None], concepts[1], np.where(is_rod[:, None], concepts[2], concepts[3]))
    clip = {lv: (f + rng.normal(0, 0.3, f.shape)).astype(np.float32)
            for lv, f in (("whole", base), ("part", base), ("subpart", sub))}
    dino = rng.normal(0, 0.1, (n, dino_dim)).astype(np.float32)
    dino[is_rod, 0] += 1
    dino[~is_rod, 1] += 1
    quats = np.tile(np.float32([1, 0, 0, 0]), (n, 1))
    return QueryScene(means, quats, np.full((n, 3), 0.003, np.float32), np.full(n, 0.8, np.float32),
                      np.full((n, 3), 0.5, np.float32), clip, dino), concepts


def run(json: bool = False, quick: bool = False, n: int = 100_000, repeats: int = 3) -> list[dict]:
    from gautoao_core.query.engine import TwoStageOptions, query_gautoao, query_langsplat
    from gautoao_core.query.pose import part_pose
    from gautoao_core.registry import load_registry

    if quick:
        n, repeats = 10_000, 1
    scene, concepts = synthetic_scene(n)
    splatter = load_registry().create("splatter", "cpu")
    neg = np.random.default_rng(1).normal(size=(4, concepts.shape[1])).astype(np.float32)
    opts = TwoStageOptions()
    t0 = time.perf_counter()
    scene.graph(opts.knn, opts.fill_radius_m)
    t_graph = time.perf_counter() - t0
    query_gautoao(scene, splatter, concepts[0], concepts[1], neg, opts)  # numba kernels loaded outside the timing
    rows = [{"benchmark": "query", "mode": "kNN graph (once per scene, cached in scene/knn_graph.npz)",
             "gaussians": n, "seconds": t_graph, "cpus": os.cpu_count()}]
    for mode in ("gautoao", "langsplat"):
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            if mode == "gautoao":
                res = query_gautoao(scene, splatter, concepts[0], concepts[1], neg, opts)
            else:
                res = query_langsplat(scene, concepts[1], neg, opts)
            part_pose(scene.means[res.part_set].astype(np.float64), res.part_relevancy[res.part_set])
            times.append(time.perf_counter() - t0)
        rows.append({"benchmark": "query", "mode": mode, "gaussians": n, "seconds": float(np.median(times)),
                     "part_gaussians": int(len(res.part_set)), "cpus": os.cpu_count(),
                     "scene": "synthetic stand-in (rod + gripper), 3x512-d CLIP, 64-d DINO"})
    if not json:
        print(f"{'mode':<58} {'Gaussians':>10} {'seconds':>8}  (median of {repeats}; the LLM call aside)")
        for r in rows:
            print(f"{r['mode']:<58} {r['gaussians']:>10} {r['seconds']:>8.3f}")
    return rows
