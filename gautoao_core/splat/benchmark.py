"""``gautoao bench splat``: forward and forward+backward time and peak memory of every usable
splatter backend on the same random scenes, all measured in one run.

Scenes: :func:`gautoao_core.splat.scenes.random_scene` (seed 0; N Gaussians uniform in a 2 m cube,
log-normal scales around ``0.5 / N**(1/3)`` m, opacities U(0.05, 0.95)) seen by one 60-degree camera
3 m away. The loss is ``sum(colors * W) + sum(depths)`` with a fixed random W.

Each (backend, configuration) runs in a fresh worker process so its peak memory is its own:
``peak_mb`` is the rise of the worker's peak resident memory (``ru_maxrss``) over its resident
memory after setup and kernel loading (CUDA: ``torch.cuda.max_memory_allocated``).
``fwd_ms`` is the forward pass with autograd recording (as in training), ``fwd_bwd_ms`` forward plus
backward; both are the minimum over the repetitions after one warm-up (the least disturbed run;
the load average is printed because other processes on a 2-core machine inflate every timing). ``ratio_fwd_bwd`` is torch-ref's
forward+backward time divided by the backend's, for the same configuration in the same run.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from typing import Any

#: (N, width=height, D) of the full run and of ``--quick``.
FULL = [(n, r, d) for n in (10_000, 100_000) for r in (128, 256) for d in (4, 16)]
QUICK = [(2_000, 64, 4), (2_000, 64, 16)]

REFERENCE_NOTE = ("torch-ref is tile-vectorised PyTorch (per 16x16 tile: the pixels x listed-Gaussians alpha "
                  "matrix, cumprod transmittance, one matmul per tile; autograd backward), not dense all-pairs")
TARGETS = [  # (n, res, d, minimum cpu speed-up over torch-ref)
    (10_000, 128, 4, 5.0),
    (100_000, 256, 4, 15.0),
    (100_000, 256, 16, 15.0),
]
PEAK_TARGET = (100_000, 256, 16, 1024.0)  # cpu peak memory below this many MB


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def _worker(backend: str, n: int, res: int, d: int, reps: int) -> dict[str, Any]:
    """Measure one configuration in this (fresh) process."""
    import resource

    import torch

    from gautoao_core.registry import load_registry
    from gautoao_core.splat.scenes import random_scene, ring_cameras

    splatter = load_registry().create("splatter", backend)
    dev = getattr(splatter, "device", "cpu")
    sc = {k: v.to(dev) for k, v in random_scene(n, d, seed=0).items()}
    V, K = ring_cameras(1, res, res)
    V, K = V.to(dev), K.to(dev)
    wgt = torch.rand(1, res, res, d, generator=torch.Generator().manual_seed(1)).to(dev)
    first_use = None
    if backend == "cpu":
        from gautoao_core.splat import cpu

        cpu._kernels()
        first_use = cpu.FIRST_USE_S

    def sync():
        if dev == "cuda":
            torch.cuda.synchronize()

    def once(backward: bool):
        p = {k: v.clone().requires_grad_(True) for k, v in sc.items()}
        sync()
        t0 = time.perf_counter()
        out = splatter.rasterize(p["means"], p["quats"], p["scales"], p["opacities"], p["colors"], V, K, res, res)
        if backward:
            ((out.colors * wgt).sum() + out.depths.sum()).backward()
        sync()
        return time.perf_counter() - t0, out

    base = _rss_mb()
    if dev == "cuda":
        torch.cuda.reset_peak_memory_stats()
        base_cuda = torch.cuda.memory_allocated()
    _, out = once(True)  # warm-up
    alpha_mean = float(out.alphas.detach().mean())
    del out
    # minimum over repetitions: the run least disturbed by other processes on the machine
    fwd = min(once(False)[0] for _ in range(reps))
    fb = min(once(True)[0] for _ in range(reps))
    if dev == "cuda":
        peak = (torch.cuda.max_memory_allocated() - base_cuda) / 2**20
    else:
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024 - base
    return {"backend": backend, "n": n, "width": res, "height": res, "channels": d,
            "fwd_ms": round(1e3 * fwd, 2), "fwd_bwd_ms": round(1e3 * fb, 2), "peak_mb": round(max(peak, 0.0), 1),
            "alpha_mean": round(alpha_mean, 3), "threads": torch.get_num_threads(), "first_use_s": first_use}


def _spawn(args: list[str], env: dict | None = None) -> dict:
    cmd = [sys.executable, "-m", "gautoao_core.splat.benchmark", "--worker", *args]
    res = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if res.returncode != 0:
        from gautoao_core.errors import GautoaoError

        raise GautoaoError(f"benchmark worker {' '.join(args)} failed:\n{res.stderr[-2000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def cold_compile_seconds() -> float:
    """Compile the numba kernels into an empty cache in a fresh process (the first-install cost)."""
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=tmp)
        return float(_spawn(["cpu", "200", "32", "3", "1"], env=env)["first_use_s"])


def run(quick: bool = False, backends: list[str] | None = None, progress=None) -> tuple[list[dict], dict]:
    """Measure. Returns (rows, info) where info holds the notes and the target checks."""
    from gautoao_core.registry import load_registry

    reg = load_registry()
    usable = [s.name for s in reg.specs("splatter") if s.availability()[0]]
    names = [b for b in (backends or usable) if b in usable]
    if "torch-ref" not in names:
        names.insert(0, "torch-ref")  # the ratio needs it
    names.sort(key=lambda b: b != "torch-ref")
    configs = QUICK if quick else FULL
    load0 = os.getloadavg()[0]
    rows = []
    for n, res, d in configs:
        for b in names:
            reps = 1 if quick else (2 if b == "torch-ref" else 7)
            row = _spawn([b, str(n), str(res), str(d), str(reps)])
            rows.append(row)
            if progress:
                progress(row)
    ref = {(r["n"], r["width"], r["channels"]): r["fwd_bwd_ms"] for r in rows if r["backend"] == "torch-ref"}
    for r in rows:
        r["ratio_fwd_bwd"] = round(ref[(r["n"], r["width"], r["channels"])] / max(r["fwd_bwd_ms"], 1e-6), 2)
    info: dict[str, Any] = {"reference": REFERENCE_NOTE, "checks": [], "cpus": os.cpu_count(),
                            "load_average_start_end": [round(load0, 2), round(os.getloadavg()[0], 2)]}
    first = [r["first_use_s"] for r in rows if r["backend"] == "cpu" and r["first_use_s"] is not None]
    if first:
        info["cpu_first_use_cached_s"] = round(min(first), 2)
    if not quick and "cpu" in names:
        info["cpu_first_use_cold_compile_s"] = round(cold_compile_seconds(), 1)
        by = {(r["backend"], r["n"], r["width"], r["channels"]): r for r in rows}
        for n, res, d, want in TARGETS:
            got = by[("cpu", n, res, d)]["ratio_fwd_bwd"]
            info["checks"].append({"check": f"cpu fwd+bwd speed-up vs torch-ref at {n}/{res}x{res}/D={d} >= {want}x",
                                   "value": got, "ok": got >= want})
        n, res, d, mb = PEAK_TARGET
        got = by[("cpu", n, res, d)]["peak_mb"]
        info["checks"].append({"check": f"cpu peak memory at {n}/{res}x{res}/D={d} < {mb:.0f} MB", "value": got,
                               "ok": got < mb})
    return rows, info


COLUMNS = ("backend", "n", "width", "height", "channels", "fwd_ms", "fwd_bwd_ms", "peak_mb", "ratio_fwd_bwd")


def format_table(rows: list[dict], info: dict) -> str:
    widths = [max(len(c), *(len(str(r[c])) for r in rows)) for c in COLUMNS]
    lines = ["  ".join(c.rjust(w) for c, w in zip(COLUMNS, widths, strict=True))]
    for r in rows:
        lines.append("  ".join(str(r[c]).rjust(w) for c, w in zip(COLUMNS, widths, strict=True)))
    lines.append("")
    lines.append(f"reference: {info['reference']}")
    if "load_average_start_end" in info:
        a, b = info["load_average_start_end"]
        lines.append(f"machine: {info['cpus']} CPUs, 1-min load average {a} at start, {b} at end")
    if "cpu_first_use_cached_s" in info:
        lines.append(f"cpu numba kernels, first use per process (cache load): {info['cpu_first_use_cached_s']} s")
    if "cpu_first_use_cold_compile_s" in info:
        lines.append(f"cpu numba kernels, first use with an empty cache (compile): {info['cpu_first_use_cold_compile_s']} s")
    for c in info.get("checks", []):
        lines.append(f"[{'ok' if c['ok'] else 'FAIL'}] {c['check']}: {c['value']}")
    return "\n".join(lines)


if __name__ == "__main__":
    if len(sys.argv) == 7 and sys.argv[1] == "--worker":
        b, n, res, d, reps = sys.argv[2], *map(int, sys.argv[3:7])
        print(json.dumps(_worker(b, n, res, d, reps)))
    else:
        sys.exit("usage: python -m gautoao_core.splat.benchmark --worker BACKEND N RES D REPS")
