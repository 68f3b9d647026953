"""Pose estimation from images (`gautoao capture poses`, estimator colmap) against known poses.

Two scenes: the rendered stand-in of :mod:`gautoao_plugins.colmap.testscene` (24 views of 320x240,
15 degrees apart; truth exact) and, when the folder is there, the real RealSense scene
``shared/data/apc-shelf-scene-0000`` (15 views of 640x480; "truth" = the robot's camera poses,
which carry their own calibration error, so these figures are agreement, not error). Each capture
loses its poses, goes through ``gautoao capture poses`` and is compared with
:func:`~gautoao_plugins.colmap.testscene.pose_errors`. ``--quick``: the rendered scene only, its
first 12 views (half a turn, still 15 degrees apart: wider steps are too far for SIFT).
"""

from __future__ import annotations

import json as _json
import os
import shutil
import tempfile
import time
from pathlib import Path

APC = Path(os.environ.get("GAUTOAO_APC_SCENE", Path(__file__).resolve().parents[3] / "shared" / "data"
                          / "apc-shelf-scene-0000"))


def _run_one(name: str, posed_src: Path, work: Path, quiet: bool) -> dict:
    import numpy as np

    from gautoao_core.capture import POSE_SOURCE_KEY, TRANSFORMS, read_capture
    from gautoao_core.cli import main

    from .testscene import pose_errors, strip_poses

    truth_cap = read_capture(posed_src, verify="none")
    truth = {f.name: truth_cap.pose(i) for i, f in enumerate(truth_cap.frames)}
    src = work / f"{name}-nopose"
    shutil.copytree(posed_src, src)
    strip_poses(src)
    out = work / f"{name}-posed"
    t0 = time.perf_counter()
    args = ["capture", "poses", str(src), "--out", str(out), "--set", "on_unregistered=drop"]
    if quiet:
        import contextlib
        import io

        with contextlib.redirect_stdout(io.StringIO()):
            rc = main(args)
    else:
        rc = main(args)
    seconds = time.perf_counter() - t0
    if rc != 0:
        return {"scene": name, "frames": len(truth), "registered": 0, "seconds": round(seconds, 2), "error": f"exit {rc}"}
    cap = read_capture(out, verify="none")
    T = cap.poses()
    T_true = np.stack([truth[f.name] for f in cap.frames])
    rep = _json.loads((out / TRANSFORMS).read_text())[POSE_SOURCE_KEY]["report"]
    e = pose_errors(T, T_true)
    return {"scene": name, "frames": len(truth), "registered": rep["registered"], "seconds": round(seconds, 2),
            "keypoints_median": rep["median_keypoints_per_image"], "points3D": rep["points3D"],
            "reprojection_px": rep["mean_reprojection_error_px"], **{k: round(v, 4) for k, v in e.items()}}


def run(json: bool = False, quick: bool = False, out: str | None = None) -> list[dict]:
    from .testscene import write_textured_capture

    work = Path(out or tempfile.mkdtemp(prefix="gautoao-bench-poses-"))
    work.mkdir(parents=True, exist_ok=True)
    rows = []
    try:
        rendered = work / "rendered"
        if not rendered.exists():
            if quick:  # 12 views over the first half turn: the same 15-degree steps
                write_textured_capture(rendered, n=24, stop=12)
            else:
                write_textured_capture(rendered)
        rows.append(_run_one("rendered", rendered, work, json))
        if not quick and (APC / "cam.info.txt").exists():
            from gautoao_core.datasets.apc import convert_apc

            apc = work / "apc"
            if not apc.exists():
                convert_apc(APC, apc)
            rows.append(_run_one("apc-real", apc, work, json))
    finally:
        if out is None:
            shutil.rmtree(work, ignore_errors=True)
    if not json:
        for r in rows:
            print("  ".join(f"{k}={v}" for k, v in r.items()))
    return rows
