"""Sim world speed: one RGB-D + labels frame at 640x480, and the default demo capture.

Targets (issue 3, on 2 cores): a 640x480 frame (ray casting, shading, the depth sensor model and
labels) within 0.2 s; the demo preset's capture (48 frames at 320x240, PNG files written) within
15 s end to end. Wall and CPU time (all threads of this process) are reported with the load
average, since wall time on a shared machine grows with other work. ``gautoao bench sim [--json] [--quick]``.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

FRAME_TARGET_S = 0.2
DEMO_TARGET_S = 15.0
OBJECTS = ("sunflowers", "mug", "hammer", "knife", "screwdriver", "spray_bottle")


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def bench_frames(width: int = 640, height: int = 480, frames: int = 12, objects: tuple[str, ...] = OBJECTS) -> list[dict]:
    """Median time of ``camera.read()`` per object over ``frames`` wrist/tilt poses."""
    from gautoao_core.registry import load_registry

    reg = load_registry()
    rows = []
    for name in objects:
        world = f"bench-{name}-{width}x{height}"  # a fresh sim world per measurement
        cam = reg.create("camera", "sim", {"object": name, "width": width, "height": height, "world": world})
        arm = reg.create("arm", "sim", {"world": world})
        with cam, arm:
            t0 = time.perf_counter()
            cam.read()  # first read also casts the static background once (cached afterwards)
            first = time.perf_counter() - t0
            q0 = arm.state().joints.copy()
            times, cpu = [], []
            for k in range(frames):
                q = q0.copy()
                q[5] += np.radians(-150 + 300 * k / max(frames - 1, 1))
                q[4] += np.radians(25.0 * (k % 2))
                arm.move_joints(q)
                t0, c0 = time.perf_counter(), time.process_time()
                f = cam.read()
                times.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
            assert f.labels is not None and f.depth.shape == (height, width)
        t = float(np.median(times))
        rows.append({"benchmark": "sim", "what": f"frame {width}x{height} rgb+depth+labels", "object": name,
                     "seconds": t, "max_seconds": float(np.max(times)), "cpu_seconds": float(np.median(cpu)),
                     "first_read_seconds": first,
                     "target_s": FRAME_TARGET_S, "ok": t <= FRAME_TARGET_S})
    return rows


def bench_demo(overrides: list[str] | None = None) -> dict:
    """Wall time of the demo preset's capture stage (config load, devices, 48 frames, files)."""
    from gautoao_core.capture import read_capture
    from gautoao_core.config import load_config, preset_path
    from gautoao_core.logs import detail
    from gautoao_core.pipeline import run_pipeline
    from gautoao_core.registry import load_registry

    with tempfile.TemporaryDirectory(prefix="gautoao-bench-sim-") as tmp:
        t0, c0 = time.perf_counter(), time.process_time()
        cfg = load_config(preset_path(), ["stages=[capture]", *(overrides or [])])
        with detail():  # the stage's own lines show at -v
            run_pipeline(cfg, load_registry(), Path(tmp) / "run")
        seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
        cap = read_capture(Path(tmp) / "run" / "capture")
        n, w, h = len(cap), cap.intrinsics.width, cap.intrinsics.height
    return {"benchmark": "sim", "what": f"demo capture {n} frames {w}x{h}", "object": cfg.capture.camera.raw_options().get("object", ""),
            "seconds": seconds, "cpu_seconds": cpu, "per_frame_s": seconds / n, "target_s": DEMO_TARGET_S, "ok": seconds <= DEMO_TARGET_S}


def run(json: bool = False, quick: bool = False) -> list[dict]:
    """Measure both; print a table unless ``json`` (the CLI prints the rows as JSON then)."""
    if quick:
        rows = bench_frames(160, 120, frames=2, objects=("sunflowers",))
        rows.append(bench_demo(["capture.camera.width=80", "capture.camera.height=60", "capture.trajectory.steps=2"]))
    else:
        rows = bench_frames()
        rows.append(bench_demo())
    for r in rows:
        r["cores"] = _cores()
        r["load_average"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    if not json:
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
        print(f"{'measurement':<40} {'object':<13} {'wall s':>8} {'cpu s':>7} {'target':>7}  ok   "
              f"(cores: {_cores()}, load average {load:.1f}: wall times grow when other work shares the cores)")
        for r in rows:
            print(f"{r['what']:<40} {r['object']:<13} {r['seconds']:>8.3f} {r['cpu_seconds']:>7.3f} {r['target_s']:>7.1f}  "
                  f"{'yes' if r['ok'] else 'NO'}")
    return rows
