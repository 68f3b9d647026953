"""A new capture with estimated poses from an existing one (``gautoao capture poses``)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CaptureError
from ..geometry import CV_TO_GL, rigidity_error
from .files import atomic_write_json, hidden_sibling, load_json
from .layout import LABELS_INFO, POSE_SOURCE_KEY, RIGID_TOL, TRANSFORMS, Capture
from .reader import read_capture


def require_new_output(dst: str | Path) -> None:
    """Raise CaptureError unless ``dst`` is absent or an empty folder (outputs never overwrite)."""
    dst = Path(dst)
    if dst.exists() and (not dst.is_dir() or any(dst.iterdir())):
        raise CaptureError(f"{dst} already exists and is not empty; choose a new output folder "
                           "(the source capture is never overwritten)")


def write_posed_capture(src: Capture, T_E_C: np.ndarray, keep: np.ndarray, dst: str | Path,
                        pose_source: dict[str, Any]) -> Path:
    """Write a new complete capture at ``dst``: the frames of ``src`` where ``keep`` is true, with
    the camera poses ``T_E_C`` (float64 (V, 4, 4), OpenCV axes, one per frame of ``src``).

    Image, depth, mask and label files are copied (``src`` is never modified) and the frames keep
    their names and every other key of their ``transforms.json`` entry. ``pose_source`` (JSON-able:
    estimator, options, report) is stored under ``transforms.json[POSE_SOURCE_KEY]``. The source
    sidecar is not carried over: its arm data, if any, would contradict the new poses.
    Everything is written into a hidden temporary folder beside ``dst``, read back strictly and only
    then renamed to ``dst``, so a failure leaves no partial capture. Raises CaptureError when
    ``dst`` exists and is not an empty folder, or is inside ``src``.
    """
    import shutil

    dst = Path(dst)
    V = len(src.frames)
    T_E_C = np.asarray(T_E_C, dtype=np.float64)
    keep = np.asarray(keep, dtype=bool)
    if T_E_C.shape != (V, 4, 4) or keep.shape != (V,):
        raise CaptureError(f"write_posed_capture: expected poses ({V}, 4, 4) and keep ({V},), got "
                           f"{T_E_C.shape} and {keep.shape}")
    if not keep.any():
        raise CaptureError("write_posed_capture: no frame to write")
    require_new_output(dst)
    src_root, dst_abs = src.root.resolve(), dst.resolve()
    if dst_abs == src_root or src_root in dst_abs.parents:
        raise CaptureError(f"{dst} is inside the source capture {src.root}; write the output elsewhere")
    tf_src = load_json(src.root / TRANSFORMS)
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(hidden_sibling(dst, lambda p: os.mkdir(p, 0o777))[0])  # umask applies (mkdtemp's is 0700)
    try:
        frames_out = []
        for i, f in enumerate(src.frames):
            if not keep[i]:
                continue
            where = f"{src.root.name}: frame {i} ({f.name})"
            if rigidity_error(T_E_C[i]) > RIGID_TOL:
                raise CaptureError(f"{where}: the estimated pose is not a rigid transform")
            entry = dict(tf_src["frames"][i])
            for key in ("file_path", "depth_file_path", "mask_path"):
                if entry.get(key):
                    _copy_into(src.root, tmp, entry[key])
            if f.label_path is not None:
                _copy_into(src.root, tmp, str(f.label_path.relative_to(src.root)))
            entry["transform_matrix"] = (T_E_C[i] @ CV_TO_GL).tolist()
            frames_out.append(entry)
        if (src.root / LABELS_INFO).exists():
            shutil.copy2(src.root / LABELS_INFO, tmp / LABELS_INFO)
        tf = {k: v for k, v in tf_src.items() if k not in ("frames", POSE_SOURCE_KEY)}
        tf["depth_unit_scale_factor"] = src.depth_scale  # the sidecar's value when the source had one
        tf[POSE_SOURCE_KEY] = pose_source
        tf["frames"] = frames_out
        atomic_write_json(tmp / TRANSFORMS, tf)
        read_capture(tmp, verify="header")  # what we wrote must pass the strict reader
        if dst.exists():
            dst.rmdir()  # empty (checked above)
        os.rename(tmp, dst)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return dst


def _copy_into(src_root: Path, dst_root: Path, rel: str) -> None:
    import shutil

    rel_path = Path(rel)
    if rel_path.is_absolute() or ".." in rel_path.parts:
        raise CaptureError(f"{src_root}: file path {rel!r} leaves the capture folder; it cannot be copied")
    target = dst_root / rel_path
    target.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy2(src_root / rel_path, target)
