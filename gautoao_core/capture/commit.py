"""The commit record: which frames a capture holds after a crash at any point of a write.

A frame's files are written in a fixed order (its images, then the sidecar, then
``transforms.json``) and ``transforms.json`` is the commit record: a frame exists once it lists it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..errors import CaptureError
from ..findings import Findings
from .files import RESTORE, load_json
from .layout import FRAME_FOLDERS, LABELS_INFO, SIDECAR, TRANSFORMS, frame_name


def committed_records(root: Path, tf_frames: list[Any], sidecar: dict[str, Any], found: Findings) -> list[Any] | None:
    """The sidecar records of the frames ``transforms.json`` lists (the commit record).

    A frame's sidecar record is written before transforms.json, so a crash between the two leaves
    exactly one record beyond the committed frames, named as the next frame: it is not part of the
    capture (``--resume`` rewrites the sidecar without it). Any other difference is an error.
    """
    raw = sidecar.get("frames")
    n = len(tf_frames)
    if isinstance(raw, list) and len(raw) == n + 1 and isinstance(raw[-1], dict) and raw[-1].get("name") == frame_name(n):
        return raw[:n]
    if not isinstance(raw, list) or len(raw) != n:
        m = len(raw) if isinstance(raw, list) else "no"
        found.add(f"{root}: {TRANSFORMS} lists {n} frames but {SIDECAR} has {m}; the capture was edited by hand "
                  "or is from two runs", RESTORE)
        return None
    return raw


def committed_frames(root: str | Path) -> tuple[list[dict[str, Any]], list[dict[str, Any]], dict[str, Any]]:
    """(transforms.json frames, their sidecar records, the sidecar's other keys) as last committed.

    For a capture being resumed: what a crash can leave (a sidecar record beyond the committed
    frames; a sidecar before the first transforms.json) reads as the last commit. Raises
    CaptureError for anything else that does not fit together.
    """
    root = Path(root)
    found = Findings()
    sidecar = load_json(root / SIDECAR) if (root / SIDECAR).exists() else {}
    tf = load_json(root / TRANSFORMS) if (root / TRANSFORMS).exists() else {"frames": []}
    if not isinstance(sidecar, dict) or not isinstance(tf, dict) or not isinstance(tf.get("frames"), list):
        raise CaptureError(f"{root}: {SIDECAR} or {TRANSFORMS} is not a capture file (expected objects with "
                           f"a 'frames' list); {RESTORE}")
    raw = committed_records(root, tf["frames"], sidecar, found) if sidecar else []
    return list(tf["frames"]), list(raw or []), {k: v for k, v in sidecar.items() if k != "frames"}


def discard_uncommitted(root: Path, next_name: str) -> None:
    """Remove what an interrupted write can leave: the next frame's image files and the temporary
    files of atomic_write_bytes (``.NAME.*.tmp``) of the capture's own files."""
    for name in (SIDECAR, TRANSFORMS, LABELS_INFO):
        for tmp in root.glob(f".{name}.*.tmp"):
            tmp.unlink(missing_ok=True)
    for folder in (root / d for d in FRAME_FOLDERS):
        if folder.is_dir():
            (folder / f"{next_name}.png").unlink(missing_ok=True)
            for tmp in folder.glob(".frame_*.png.*.tmp"):
                tmp.unlink(missing_ok=True)

