"""Mask de-duplication: vectorised vs the per-pair Python loop, on one synthetic mask set.

The set imitates one SAM level on a 640x480 image: 200 ellipses of many sizes, a fifth of them
jittered near-duplicates of others and some nested inside others, scores in [0.6, 1]. Both
implementations run in the same process on the same masks; the speed-up is their ratio and the
kept indices must be identical (otherwise the benchmark fails).
"""

from __future__ import annotations

import os
import time

import numpy as np

from gautoao_core.errors import GautoaoError


def synthetic_masks(n: int = 200, height: int = 480, width: int = 640, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """bool (n, height, width) masks and float32 (n,) scores, deterministic for a seed."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[:height, :width].astype(np.float32)
    masks = np.zeros((n, height, width), bool)
    params: list[tuple[float, float, float, float, float]] = []
    for i in range(n):
        kind = rng.uniform()
        if i > 10 and kind < 0.2:  # near-duplicate of an earlier mask
            cx, cy, ax, ay, th = params[rng.integers(len(params))]
            cx, cy = cx + rng.normal(0, 2), cy + rng.normal(0, 2)
            ax, ay = ax * rng.uniform(0.95, 1.05), ay * rng.uniform(0.95, 1.05)
        elif i > 10 and kind < 0.35:  # nested inside an earlier mask
            cx, cy, ax, ay, th = params[rng.integers(len(params))]
            ax, ay = ax * rng.uniform(0.2, 0.5), ay * rng.uniform(0.2, 0.5)
        else:
            cx, cy = rng.uniform(0, width), rng.uniform(0, height)
            ax, ay = np.exp(rng.uniform(np.log(8), np.log(250), 2))
            th = rng.uniform(0, np.pi)
        params.append((cx, cy, ax, ay, th))
        c, s = np.cos(th), np.sin(th)
        u = (xx - cx) * c + (yy - cy) * s
        v = -(xx - cx) * s + (yy - cy) * c
        masks[i] = (u / ax) ** 2 + (v / ay) ** 2 <= 1.0
        if not masks[i].any():
            masks[i, int(np.clip(cy, 0, height - 1)), int(np.clip(cx, 0, width - 1))] = True
    scores = rng.uniform(0.6, 1.0, n).astype(np.float32)
    return masks, scores


def run(json: bool = False, quick: bool = False, n: int = 200, repeats: int = 5) -> list[dict]:
    """Time both implementations on ``n`` masks of 640x480 (40 and one repeat if ``quick``).

    Prints a table unless ``json`` (then ``gautoao bench`` prints the returned rows as JSON).
    """
    from gautoao_core.masks import dedup_masks, dedup_masks_reference

    if quick:
        n, repeats = min(n, 40), 1
    masks, scores = synthetic_masks(n)
    dedup_masks(masks[:4], scores[:4])  # compile / load the kernel outside the timing
    t0 = time.perf_counter()
    ref = dedup_masks_reference(masks, scores)
    t_loop = time.perf_counter() - t0
    rows: list[dict] = [{"benchmark": "dedup", "impl": "per-pair loop (reference)", "masks": n,
                         "size": "640x480", "seconds": t_loop, "kept": int(len(ref)), "speedup": 1.0}]
    for method in ("packed", "matmul"):
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            got = dedup_masks(masks, scores, method=method)
            times.append(time.perf_counter() - t0)
        if not np.array_equal(got, ref):
            raise GautoaoError(f"dedup benchmark: method '{method}' kept {got.tolist()} but the reference kept {ref.tolist()}")
        t = float(np.median(times))
        rows.append({"benchmark": "dedup", "impl": f"vectorised ({method}, median of {repeats})", "masks": n,
                     "size": "640x480", "seconds": t, "kept": int(len(got)), "speedup": t_loop / t})
    for row in rows:
        row["cpus"] = os.cpu_count()
    if not json:
        print(f"{'implementation':<36} {'seconds':>9} {'kept':>5} {'speed-up':>9}")
        for row in rows:
            print(f"{row['impl']:<36} {row['seconds']:>9.4f} {row['kept']:>5} {row['speedup']:>8.1f}x")
    return rows
