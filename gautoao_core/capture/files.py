"""Atomic file writes, PNG and depth encoding, and the JSON reads of a capture's files."""

from __future__ import annotations

import json
import os
import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from ..errors import CaptureError
from ..findings import Findings

_Made = TypeVar("_Made")

#: The fix named for a capture file that does not read or does not fit the others.
RESTORE = "restore the file from the original capture (copy it again) or re-capture"


def atomic_write_bytes(path: Path, data: bytes, *, durable: bool = True) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder and a rename.

    ``durable`` also fsyncs before the rename (survives power loss: used for captured data);
    derived files that a stage can recompute skip it, which is much faster. The file gets the mode
    a plain ``open()`` would give it (0666 & ~umask): mkstemp's 0600 would keep a report or a
    capture from being shared or served.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    # O_EXCL: never opens an existing file or a planted symlink; the kernel applies the umask to
    # 0666, as for open(path, "wb")
    tmp, fd = hidden_sibling(path, lambda p: os.open(p, flags, 0o666))
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            if durable:
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def hidden_sibling(path: Path, create: Callable[[str], _Made]) -> tuple[str, _Made]:
    """``create(name)`` for a fresh hidden name ``.<path.name>.<random>.tmp`` beside ``path``;
    ``create`` must raise FileExistsError when the name is taken (then another is tried)."""
    for _ in range(100):
        name = str(path.parent / f".{path.name}.{os.urandom(6).hex()}.tmp")
        try:
            return name, create(name)
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary name beside {path} after 100 tries")


def atomic_write_json(path: Path, obj: Any) -> None:
    atomic_write_bytes(path, (json.dumps(obj, indent=2) + "\n").encode())


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of a uint8 HxW, uint8 HxWx3 (RGB) or uint16 HxW image."""
    import cv2

    img = image
    if img.ndim == 3:
        img = np.ascontiguousarray(img[:, :, ::-1])  # OpenCV writes BGR
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise CaptureError(f"could not encode a {image.dtype} {image.shape} image as PNG")
    return buf.tobytes()


def atomic_write_png(path: Path, image: np.ndarray) -> None:
    atomic_write_bytes(path, encode_png(image))


def read_png(path: Path, *, color: bool) -> np.ndarray:
    """Read a PNG: RGB uint8 HxWx3 when ``color``, else the stored single channel unchanged."""
    import cv2

    flag = cv2.IMREAD_COLOR if color else cv2.IMREAD_UNCHANGED
    img = cv2.imread(str(path), flag)
    if img is None:
        raise CaptureError(f"{path}: unreadable or corrupt image file")
    if color:
        return np.ascontiguousarray(img[:, :, ::-1])
    if img.ndim == 3:
        img = img[:, :, 0]
    return img


def png_size(path: Path) -> tuple[int, int] | None:
    """(width, height) from a PNG header without decoding; None if not a PNG."""
    with open(path, "rb") as f:
        head = f.read(24)
    if len(head) < 24 or head[:8] != b"\x89PNG\r\n\x1a\n":
        return None
    w, h = struct.unpack(">II", head[16:24])
    return int(w), int(h)


def depth_to_png(depth_m: np.ndarray, depth_scale: float = 0.001) -> np.ndarray:
    """float32 metres (0/NaN = none) -> uint16 units of ``depth_scale``; out-of-range -> 0."""
    d = np.nan_to_num(depth_m.astype(np.float64), nan=0.0) / depth_scale
    d = np.where((d > 0) & (d < 65535.5), np.round(d), 0)
    return d.astype(np.uint16)


def depth_from_png(raw: np.ndarray, depth_scale: float = 0.001) -> np.ndarray:
    """uint16 depth units -> float32 metres (0 stays 0 = no reading)."""
    return (raw.astype(np.float32) * np.float32(depth_scale)).astype(np.float32)


def load_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise CaptureError(f"{path} is missing") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CaptureError(f"{path}: not valid JSON ({exc})") from None


def json_or_problem(path: Path, found: Findings, fix: str = RESTORE) -> Any:
    """The parsed JSON file, or None after reporting why it does not read (missing, not JSON)."""
    try:
        return load_json(path)
    except CaptureError as exc:
        found.add(str(exc), fix)
        return None

