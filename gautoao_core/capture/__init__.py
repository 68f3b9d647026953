"""The capture folder: layout, writer, commit record, reader and validation, posed copies.

Layout (docs/capture-format.md)::

    CAPTURE/
      transforms.json          nerfstudio-compatible: intrinsics + per-frame camera-to-object
                               transform (= T_E_C, OpenGL axes), file paths
      gautoao_capture.json     sidecar with the raw robot data: T_W_C, per-frame T_W_E, joints,
                               both clocks' timestamps, depth scale, serials, sources (plugins+options)
      images/frame_00000.png   RGB uint8
      depth/frame_00000.png    uint16 millimetres (value * depth_scale = metres; 0 = no reading)
      masks/frame_00000.png    optional, uint8 0/255: pixels rigid in E (object + gripper)
      labels/frame_00000.png   optional ground truth: 0 background, 1 gripper, 10+k part k
      labels.json              optional: object, description, parts, synonyms, tasks

Writes are atomic: every file is written under a temporary name and renamed. A frame's files are
written in a fixed order (its images, then the sidecar, then ``transforms.json``) and
``transforms.json`` is the commit record: a frame exists once it lists it. A crash can only leave
the next frame's image files and one sidecar record beyond the committed frames; readers ignore
both and ``CaptureWriter(..., resume=True)`` removes them and continues after the last committed
frame. Paths in the JSON files must stay inside the folder.
"""

from __future__ import annotations

from .commit import committed_frames
from .files import (
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_png,
    depth_from_png,
    depth_to_png,
    encode_png,
    hidden_sibling,
    json_or_problem,
    load_json,
    png_size,
    read_png,
)
from .layout import (
    FORMAT_VERSION,
    FRAME_FOLDERS,
    LABELS_INFO,
    POSE_SOURCE_KEY,
    SIDECAR,
    TRANSFORMS,
    Capture,
    CaptureFrame,
    frame_name,
)
from .posed import require_new_output, write_posed_capture
from .reader import capture_digest, inspect_capture, read_capture
from .writer import CaptureWriter

__all__ = [
    "FORMAT_VERSION", "FRAME_FOLDERS", "LABELS_INFO", "POSE_SOURCE_KEY", "SIDECAR", "TRANSFORMS", "Capture",
    "CaptureFrame", "CaptureWriter", "atomic_write_bytes", "capture_digest", "atomic_write_json", "atomic_write_png",
    "committed_frames", "depth_from_png", "depth_to_png", "encode_png", "frame_name", "hidden_sibling",
    "inspect_capture", "json_or_problem", "load_json", "png_size", "read_capture", "read_png", "require_new_output",
    "write_posed_capture",
]
