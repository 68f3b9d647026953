"""Compile every numba kernel into the per-user cache ahead of the first run (``gautoao kernels``).

A run compiles the kernels it uses on first call, one after the other in its own process (about a
minute of CPU on a 2-core machine for the fit's). Run once per machine (after install, or in a CI
image), this does the same work in parallel worker processes, each exercising one group of kernels
through the same wrappers a run calls (so the argument types, hence numba's signatures, are the
ones a run needs), and writes them to :func:`gautoao_core.kernel_cache.cache_dir`. Later runs load
them from there. A group whose kernels are already cached finishes in about a second.
"""

from __future__ import annotations

import importlib
import os
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from typing import Any

import numpy as np

#: group -> "module:function" exercising its kernels on a tiny problem, largest first (so that a
#: pool smaller than the list starts the long ones first).
GROUPS: dict[str, str] = {
    "fit": "gautoao_core.kernel_build:warm_fit",
    "splat": "gautoao_core.kernel_build:warm_splat",
    "query": "gautoao_core.kernel_build:warm_query",
    "masks": "gautoao_core.kernel_build:warm_masks",
}


def warm_fit() -> None:
    """The fit's fused image loss and moving-colour kernels (``reconstruct/_numba_loss``, ``_numba_colour``),
    forward and backward, through :func:`~gautoao_core.reconstruct.losses.image_loss_fused` and
    :func:`~gautoao_core.reconstruct.appearance.moved_colours_fused`."""
    import torch

    from .reconstruct.appearance import moved_colours_fused
    from .reconstruct.losses import LossWeights, image_loss_fused

    h, w, n = 8, 8, 4
    g = torch.Generator().manual_seed(0)
    colors = torch.rand(1, h, w, 3, generator=g, requires_grad=True)
    alphas = torch.rand(1, h, w, 1, generator=g, requires_grad=True)
    depths = torch.rand(1, h, w, 1, generator=g, requires_grad=True)
    bg = torch.rand(1, h, w, 3, generator=g, requires_grad=True)
    mask = torch.ones(1, h, w, 1)
    loss, _ = image_loss_fused(colors, alphas, depths, torch.rand(1, h, w, 3, generator=g), mask, mask.clone(), bg,
                               torch.rand(1, h, w, 1, generator=g),
                               LossWeights(ssim=0.2, depth=0.1, alpha=0.1, extent=0.2))
    loss.backward()

    params = {"means": torch.rand(n, 3, generator=g), "quats": torch.tensor([[1.0, 0, 0, 0]] * n),
              "sh0": torch.rand(n, 3, generator=g), "sh_rest": torch.zeros(n, 3, 3),
              "normals": torch.tensor([[0.0, 0, 1]] * n), "specular": torch.zeros(n, 2)}
    for p in params.values():
        p.requires_grad_(True)
    shading = {"model": "phong", "light_W": torch.tensor([0.0, 0, 1]), "ambient": torch.tensor(0.3),
               "diffuse": torch.tensor(0.7)}
    means, quats, rgb = moved_colours_fused(params, torch.zeros(3), shading, torch.eye(3), torch.eye(4))
    (means.sum() + quats.sum() + rgb.sum()).backward()


def warm_splat() -> None:
    """The CPU splatter's projection and rasteriser kernels (``splat/_numba_*``), as its first use compiles them."""
    from .splat.cpu import _kernels

    _kernels()


def warm_query() -> None:
    """The query's graph searches (``query/_graph_kernels``): the flood fill and connected pieces."""
    from .query.graph import components, flood_fill, knn_graph

    points = np.random.default_rng(0).random((16, 3))
    graph = knn_graph(points, 4, 1.0)
    flood_fill(0, graph, np.ones((16, 2)), -np.inf)
    components(graph)


def warm_masks() -> None:
    """The mask de-duplication's pairwise popcount (``_dedup_kernel``), used with automatic masks."""
    from .masks import pairwise_intersections

    masks = np.zeros((2, 8, 70), bool)
    masks[0, :4] = masks[1, 2:] = True
    pairwise_intersections(masks)


def build_group(name: str) -> dict[str, Any]:
    """Run group ``name``'s warm-up in this process; what numba compiled for it (nothing when cached)."""
    from .kernel_cache import CompileRecorder, configure

    configure()
    module, _, func = GROUPS[name].partition(":")
    t0, c0 = time.perf_counter(), time.process_time()
    with CompileRecorder() as rec:
        getattr(importlib.import_module(module), func)()
    return {"group": name, "compiled": len(rec.records), "compile_s": round(rec.seconds, 3),
            "wall_s": round(time.perf_counter() - t0, 3), "cpu_s": round(time.process_time() - c0, 3)}


def build(jobs: int | None = None) -> dict[str, Any]:
    """Compile every group of :data:`GROUPS` in ``jobs`` worker processes (default: one per core, at most
    one per group). Returns the cache folder, the wall time and one row per group."""
    from .kernel_cache import cache_dir, configure

    configure()  # workers inherit NUMBA_CACHE_DIR
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(GROUPS)))
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn")) as pool:
        rows = list(pool.map(build_group, GROUPS))
    return {"cache_dir": str(cache_dir()), "jobs": jobs, "wall_s": round(time.perf_counter() - t0, 3),
            "compiled": sum(r["compiled"] for r in rows), "groups": rows}


__all__ = ["GROUPS", "build", "build_group", "warm_fit", "warm_masks", "warm_query", "warm_splat"]
