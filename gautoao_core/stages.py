"""Stage functions of the pipeline that live in the core (see pipeline.STAGE_FUNCTIONS).

``capture_stage(ctx)``: builds the camera and the arm of ``ctx.cfg.capture`` from the registry,
finds T_W_C (config matrix, then ``T_W_C_file``, then the camera's own), runs the capture loop into
``ctx.capture_dir`` and writes ``capture_summary.json`` there. With ``capture.input`` set it only
validates that capture and touches no device.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .capture import atomic_write_json, read_capture
from .config import resolve_path
from .errors import ConfigError

SUMMARY_FILE = "capture_summary.json"


def resolve_T_W_C(capture_cfg: Any, base_cfg: Any, camera: Any) -> tuple[np.ndarray, str]:
    """(T_W_C 4x4 float64, where it came from): config matrix, calibration file, or the (connected)
    camera's own pose; ``camera=None`` only checks the first two (before any device is touched)."""
    if capture_cfg.T_W_C is not None:
        T = np.asarray(capture_cfg.T_W_C, dtype=np.float64)
        if T.shape != (4, 4):
            raise ConfigError(f"capture.T_W_C: expected a 4x4 matrix (4 rows of 4 numbers), got shape {T.shape}")
        return T, "capture.T_W_C"
    if capture_cfg.T_W_C_file is not None:
        from .calibration import load_T_W_C

        path = resolve_path(base_cfg, capture_cfg.T_W_C_file)
        assert path is not None
        return load_T_W_C(path), str(path)
    T = camera.T_W_C() if camera is not None else None
    if T is None:
        raise ConfigError("capture: the camera pose in the robot base frame is unknown; set capture.T_W_C_file to "
                          "the calibration.json written by `gautoao calibrate` (or capture.T_W_C to a 4x4 matrix)")
    return np.asarray(T, dtype=np.float64), "camera"


def capture_stage(ctx: Any) -> Any:
    """Run (or, with ``capture.input``, validate) the capture of a run. Returns the summary or Capture."""
    from .acquisition import run_capture

    cc = ctx.cfg.capture
    out: Path = ctx.capture_dir
    if cc.input is not None:
        cap = read_capture(out)
        ctx.log(f"capture: using the existing capture {out} ({len(cap)} frames); no device is used")
        return cap
    if cc.T_W_C is not None or cc.T_W_C_file is not None:  # a bad calibration file fails before any motion
        resolve_T_W_C(cc, ctx.cfg, None)
    camera = cc.camera.create(ctx.registry)
    arm = cc.arm.create(ctx.registry)
    sources = {"camera": cc.camera.describe(), "arm": cc.arm.describe()}
    summary = None
    try:
        with camera, arm:
            T_W_C, origin = resolve_T_W_C(cc, ctx.cfg, camera)
            sources["T_W_C_from"] = origin
            tool = arm.tool_model()  # the gripper's geometry in E, for the query (query/gripper.py)
            if tool is not None:
                sources["tool"] = tool
            try:
                summary = run_capture(camera, arm, out, T_W_C, trajectory=cc.trajectory, loop=cc.loop,
                                      resume=ctx.resume, sources=sources, labels_info=camera.labels_info(),
                                      show_progress=True)
            except BaseException as exc:
                summary = getattr(exc, "summary", None)
                raise
    finally:
        if summary is not None:
            for line in summary.lines():
                ctx.log(line)
            if out.exists():
                atomic_write_json(out / SUMMARY_FILE, summary.to_json())
    return summary
