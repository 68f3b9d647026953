"""Stage functions of the pipeline that live in the core (see pipeline.STAGE_FUNCTIONS).

``capture_stage(ctx)``: builds the camera and the arm of ``ctx.cfg.capture`` from the registry,
finds T_W_C (config matrix, then ``T_W_C_file``, then the camera's own), runs the capture loop into
``ctx.capture_dir`` and writes ``capture_summary.json`` there, holding the folder's lock
(``folders.folder_lock``) throughout. With ``capture.input`` set it only validates that capture
and touches no device.

``check_capture_output(ctx)`` holds every refusal known before a device is touched: the folder is
a file or holds something other than a capture, it holds a capture and ``--resume`` is not given,
or ``--resume`` is given with camera options other than those its frames were taken with (the
provenance of the frames in the sidecar is never rewritten; arm options may change on resume).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from .capture import SIDECAR, TRANSFORMS, atomic_write_json, read_capture
from .config import resolve_path
from .errors import CaptureError, ConfigError
from .folders import CAPTURE_ENTRIES, check_output_dir, folder_lock, make_dir
from .logs import get_logger

log = get_logger("gautoao.capture")  # the capture stage's lines are tagged [capture]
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
    T_cam = camera.T_W_C() if camera is not None else None
    if T_cam is None:
        raise ConfigError("capture: the camera pose in the robot base frame is unknown; set capture.T_W_C_file to "
                          "the calibration.json written by `gautoao calibrate` (or capture.T_W_C to a 4x4 matrix)")
    return np.asarray(T_cam, dtype=np.float64), "camera"


def check_capture_output(ctx: Any) -> None:
    """Refuse the capture folder of ``ctx`` before anything is written or moved (see module doc)."""
    out: Path = ctx.capture_dir
    check_output_dir(out, CAPTURE_ENTRIES, "capture")
    if not ((out / SIDECAR).exists() or (out / TRANSFORMS).exists()):
        return
    if not ctx.resume:
        raise CaptureError(f"{out} already holds a capture; use --resume to continue it or choose another output folder")
    try:
        side = json.loads((out / SIDECAR).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return  # the capture writer names what is wrong with the sidecar
    if not isinstance(side, dict) or not side.get("frames") or not isinstance(side.get("sources"), dict):
        return  # no frames yet (started afresh) or no record to compare with
    # The camera's options made the images; the arm's (speed, connection, after a fault) may change.
    new = json.loads(json.dumps(ctx.cfg.capture.camera.describe()))
    old = side["sources"].get("camera")
    if isinstance(old, dict) and old != new:
        keys = sorted(k for k in {*old, *new} if old.get(k) != new.get(k))
        diff = ", ".join(f"{k}: {old.get(k)!r} -> {new.get(k)!r}" for k in keys[:3])
        raise CaptureError(f"{out}: cannot resume, capture.camera differs from the one its frames were taken with "
                           f"({diff}); resume with the same camera options or capture into a new folder")


def capture_stage(ctx: Any) -> Any:
    """Run (or, with ``capture.input``, validate) the capture of a run. Returns the summary or Capture."""
    cc = ctx.cfg.capture
    out: Path = ctx.capture_dir
    if cc.input is not None:
        cap = read_capture(out)
        log.info(f"using the existing capture {out} ({len(cap)} frames); no device is used")
        return cap
    if cc.T_W_C is not None or cc.T_W_C_file is not None:  # a bad calibration file fails before any motion
        resolve_T_W_C(cc, ctx.cfg, None)
    check_capture_output(ctx)
    make_dir(out)
    with folder_lock(out):
        check_capture_output(ctx)  # again under the lock: another capture may have written meanwhile
        return _capture(ctx, out)


def _capture(ctx: Any, out: Path) -> Any:
    from .acquisition import run_capture

    cc = ctx.cfg.capture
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
                                      resume=ctx.resume, sources=sources,
                                      show_progress=True, extra_targets=getattr(ctx, "extra_targets", None))
            except BaseException as exc:
                summary = getattr(exc, "summary", None)
                raise
    finally:
        if summary is not None:
            for line in summary.lines():
                log.info(line)
            if out.exists():
                try:
                    atomic_write_json(out / SUMMARY_FILE, summary.to_json())
                except OSError as exc:  # a full disk must not hide the capture's own error
                    log.warning(f"could not write {out / SUMMARY_FILE} ({exc.strerror or exc})")
    return summary
