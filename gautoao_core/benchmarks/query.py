"""Query latency through the Python API on a 100k-Gaussian scene: `gautoao bench query`.

The scene is synthetic (a stand-in, named as one): N Gaussians in the shape of a knife held by a
gripper block (a rod whose upper part is the blade, lower part the handle), with 512-d CLIP
features at three levels and 64-d DINO features. Its CLIP features are made the way learning-free
lifting makes them: each Gaussian averages a few "mask embeddings" of its region (the region's
phrase embedded by the ``sim-clip`` text model, plus per-mask noise), so they span a few dozen
dimensions, as lifted features do. The scene is wrapped in :class:`gautoao_core.api.Scene` as
:meth:`Scene.load` wraps a built one (kNN graph, feature compression, text LRU, once).

Timed: :meth:`Scene.answer` for 20 (object, task) pairs that the scene has not answered before
(10 phrasings of the object, 20 tasks; the ``expert`` selector picks the part), after one warm-up
pair that loads the numba kernels. Reported: median and p90 wall seconds per mode, the median CPU
seconds of the process, the one-off per-scene preparation, and the load average. Each answer
runs on ``query.threads`` threads (default 1, :mod:`gautoao_core.query.threads`).
"""

from __future__ import annotations

import os
import time
from typing import Any

import numpy as np

OBJECTS = ["knife", "kitchen knife", "a knife", "bread knife", "chef's knife", "the knife", "a kitchen knife",
           "a bread knife", "a chef's knife", "the kitchen knife"]
TASKS = ["cut bread", "slice bread", "cut the vegetables", "spread butter", "chop onions", "dice carrots",
         "peel an apple", "cut cheese", "slice ham", "slice tomatoes", "hand it over", "hand it to someone",
         "give it to someone", "pass it", "pass it to me", "hand it to the chef", "give it to the cook",
         "hand it over please", "chop herbs", "cut the cake"]


def synthetic_scene(clip: Any, n: int = 100_000, dino_dim: int = 64, masks: int = 6, seed: int = 0) -> Any:
    """A QueryScene stand-in: a knife (blade above z = 14 cm, handle below) and a gripper block, metres."""
    from gautoao_core.query.engine import QueryScene

    rng = np.random.default_rng(seed)
    n_rod = int(n * 0.6)
    rod = np.stack([rng.normal(0, 0.006, n_rod), rng.normal(0, 0.006, n_rod), rng.uniform(0.03, 0.25, n_rod)], 1)
    m = n - n_rod
    grip = np.stack([rng.uniform(-0.04, 0.04, m), rng.uniform(-0.015, 0.015, m), rng.uniform(-0.03, 0.03, m)], 1)
    means = np.concatenate([rod, grip]).astype(np.float32)
    is_rod = np.arange(n) < n_rod
    region = np.where(is_rod, np.where(means[:, 2] > 0.14, 0, 1), 2)  # blade, handle, gripper
    text = np.asarray(clip.embed_text(["blade", "handle", "gripper", "kitchen knife"]), np.float32)
    per_level = {"whole": np.where(is_rod, 3, 2), "part": np.where(is_rod, 3, 2), "subpart": region}
    feats = {}
    for lv, concept in per_level.items():
        # masks x concepts mask embeddings; each Gaussian blends three masks of its concept
        bank = text[None] + rng.normal(0, 0.3 / np.sqrt(text.shape[1]), (masks,) + text.shape).astype(np.float32)
        pick = rng.integers(0, masks, (n, 3))
        feats[lv] = bank[pick, concept[:, None]].mean(1).astype(np.float32)
    dino = rng.normal(0, 0.1, (n, dino_dim)).astype(np.float32)
    dino[is_rod, 0] += 1
    dino[~is_rod, 1] += 1
    quats = np.tile(np.array([1, 0, 0, 0], np.float32), (n, 1))
    return QueryScene(means, quats, np.full((n, 3), 0.003, np.float32), np.full(n, 0.8, np.float32),
                      np.full((n, 3), 0.5, np.float32), feats, dino)


def synthetic_api_scene(n: int = 100_000, overrides: tuple[str, ...] = ()) -> tuple[Any, float]:
    """The synthetic scene as an API :class:`~gautoao_core.api.Scene`; also the preparation seconds."""
    from gautoao_core.api import Scene
    from gautoao_core.config import load_config, resolve
    from gautoao_core.query.answer import SceneContext
    from gautoao_core.registry import load_registry

    reg = load_registry()
    cfg = load_config(data={"preprocess": {"clip": {"plugin": "sim-clip"}}, "reconstruct": {"splatter": {"plugin": "cpu"}},
                            "query": {"heatmap_views": 0}}, overrides=overrides)
    resolve(cfg, reg, stages=["preprocess", "reconstruct", "query"])
    clip = cfg.preprocess.clip.create(reg)
    q = synthetic_scene(clip, n)
    K = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])
    sc = SceneContext(scene=q, splatter=cfg.reconstruct.splatter.create(reg), clip=clip, T_E_C=np.zeros((0, 4, 4)),
                      K=K, width=320, height=240, T_W_E=None, vocabulary=["blade", "handle"],
                      description="a kitchen knife")
    t0 = time.perf_counter()
    scene = Scene.from_context(sc, cfg, reg)
    return scene, time.perf_counter() - t0


def time_queries(scene: Any, pairs: list[tuple[str, str]]) -> tuple[list[float], list[float]]:
    """Seconds of each :meth:`Scene.answer` call: wall clock, and CPU time of this process (all its
    threads; on a shared machine the wall time also holds the waits for a core)."""
    wall, cpu = [], []
    for obj, task in pairs:
        t0, c0 = time.perf_counter(), time.process_time()
        scene.answer(obj, task)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return wall, cpu


def run(json: bool = False, quick: bool = False, n: int = 100_000, queries: int = 20) -> list[dict]:
    from gautoao_core.api import Scene

    if quick:
        n, queries = 10_000, 4
    pairs = [(OBJECTS[i % len(OBJECTS)], TASKS[i % len(TASKS)]) for i in range(queries)]
    scene, prep = synthetic_api_scene(n)
    basis = scene.gaussians.clip_basis
    rows: list[dict] = [{"benchmark": "query", "mode": "scene preparation (once: kNN graph, feature compression)",
                         "gaussians": n, "seconds": prep, "clip_dim": None if basis is None else basis.dim}]
    for mode in ("gautoao", "langsplat"):
        s = scene if mode == "gautoao" else Scene(scene.context, scene.config.model_copy(deep=True), scene.registry)
        s.config.query.mode = mode
        s.answer("a warm-up knife", "warm it up", part="blade")  # numba kernels load outside the timing
        times, cpu = time_queries(s, pairs)
        ans = s.answer(*pairs[0])
        rows.append({"benchmark": "query", "mode": mode, "gaussians": n, "queries": len(times),
                     "seconds": float(np.median(times)), "p90_s": float(np.percentile(times, 90)),
                     "cpu_s": float(np.median(cpu)),
                     "part": ans.part, "part_gaussians": int(len(ans.indices)), "cpus": os.cpu_count(),
                     "load_average": [round(x, 2) for x in os.getloadavg()],
                     "scene": "synthetic stand-in (knife + gripper), 3 CLIP levels 512-d lifted-like, 64-d DINO"})
    if not json:
        print(f"{'mode':<58} {'Gaussians':>9} {'median s':>9} {'p90 s':>7} {'CPU s':>7}  "
              f"(Scene.answer, {queries} new pairs)")
        for r in rows:
            more = f"{r['p90_s']:>7.3f} {r['cpu_s']:>7.3f}" if "p90_s" in r else ""
            print(f"{r['mode']:<58} {r['gaussians']:>9} {r['seconds']:>9.3f} {more}")
        print(f"load average {os.getloadavg()[0]:.2f} / {os.getloadavg()[1]:.2f} / {os.getloadavg()[2]:.2f} "
              f"on {os.cpu_count()} CPUs")
    return rows
