"""Convert ``shared/data/apc-shelf-scene-0000`` (APC 2016 vision toolbox sample scene) into a capture.

The scene is static and the camera moves on an arm; as the dataset's README explains, that is the
same data as a static camera watching a moving object: E := the scene's world frame, W := the
camera frame (T_W_C = identity), T_W_E(i) = inverse(camera_to_world(i)), so that
T_E_C(i) = inv(T_W_E(i)) @ T_W_C = camera_to_world(i).

Depth PNGs use a bit-rotated encoding: ``metres = (((d >> 3) | (d << 13)) & 0xFFFF) / 10000``.
Everything in the scene is rigid in E, so the mask is every pixel with a depth reading in
``[min_depth_m, max_depth_m]`` (small holes closed), which drops the far background and pixels
the sensor did not measure.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..capture import CaptureWriter, read_png
from ..errors import CaptureError
from ..geometry import invert
from ..types import ArmState, Frame, Intrinsics


def decode_depth(raw: np.ndarray) -> np.ndarray:
    """uint16 bit-rotated APC depth -> float32 metres (0 = no reading)."""
    d = raw.astype(np.uint32)
    return ((((d >> 3) | (d << 13)) & 0xFFFF).astype(np.float32) / np.float32(10000.0)).astype(np.float32)


def _matrices(text: str) -> list[tuple[str, np.ndarray]]:
    """(heading, matrix) for every ``# heading`` followed by rows of numbers in cam.info.txt."""
    out: list[tuple[str, np.ndarray]] = []
    heading: str | None = None
    rows: list[list[float]] = []
    for line in text.splitlines() + ["#"]:
        s = line.strip()
        if s.startswith("#"):
            if heading is not None and rows:
                out.append((heading, np.array(rows, np.float64)))
            heading, rows = s.lstrip("# ").strip(), []
        elif s:
            rows.append([float(x) for x in s.split()])
    return out


def read_cam_info(path: Path) -> tuple[np.ndarray, dict[int, np.ndarray]]:
    """(colour K 3x3, {frame number: camera-to-world 4x4 (OpenCV axes)})."""
    mats = _matrices(Path(path).read_text())
    K = next((m for h, m in mats if h.lower().startswith("color camera intrinsic")), None)
    if K is None or K.shape != (3, 3):
        raise CaptureError(f"{path}: no 3x3 'Color camera intrinsic matrix'")
    poses = {}
    for h, m in mats:
        hit = re.search(r"camera pose\) for frame-(\d+)", h)
        if hit and m.shape == (4, 4):
            poses[int(hit.group(1))] = m
    if not poses:
        raise CaptureError(f"{path}: no 'Camera-to-world extrinsic matrix (camera pose) for frame-N' entries")
    return K, poses


def scene_mask(depth: np.ndarray, min_depth_m: float, max_depth_m: float) -> np.ndarray:
    import cv2

    m = ((depth >= min_depth_m) & (depth <= max_depth_m)).astype(np.uint8)
    return np.asarray(cv2.morphologyEx(m, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))) > 0


def convert_apc(src: str | Path, dst: str | Path, *, min_depth_m: float = 0.2, max_depth_m: float = 1.0) -> Path:
    """Write a capture folder at ``dst`` from the APC scene folder ``src``; returns ``dst``."""
    src, dst = Path(src), Path(dst)
    info = src / "cam.info.txt"
    if not info.is_file():
        raise CaptureError(f"{src}: not an APC scene folder (no cam.info.txt)")
    K, poses = read_cam_info(info)
    colors = sorted(src.glob("frame-*.color.png"))
    if not colors:
        raise CaptureError(f"{src}: no frame-NNNNNN.color.png files")
    first = read_png(colors[0], color=True)
    h, w = first.shape[:2]
    intr = Intrinsics(w, h, float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]))
    writer = CaptureWriter(dst, intr, np.eye(4), depth_scale=0.0001,
                           sources={"dataset": "apc-shelf-scene-0000", "converter": "gautoao_core.datasets.apc",
                                    "mask": f"valid depth in [{min_depth_m}, {max_depth_m}] m"})
    for c in colors:
        num = int(c.name.split("-")[1].split(".")[0])
        if num not in poses:
            raise CaptureError(f"{info}: no camera pose for {c.name}")
        rgb = read_png(c, color=True)
        depth = decode_depth(read_png(src / c.name.replace(".color.", ".depth."), color=False))
        T_W_E = invert(poses[num])
        writer.write_frame(Frame(rgb=rgb, depth=depth, K=intr.K, timestamp=float(num)),
                           ArmState(T_W_E=T_W_E, joints=np.zeros(6), timestamp=float(num)),
                           mask=scene_mask(depth, min_depth_m, max_depth_m), extra={"source_frame": c.name})
    return dst


def main(argv: list[str] | None = None) -> int:
    """``python -m gautoao_core.datasets.apc SRC DST``: convert, then print the capture folder."""
    import argparse

    p = argparse.ArgumentParser(prog="python -m gautoao_core.datasets.apc", description=__doc__.split("\n\n")[0])
    p.add_argument("src", type=Path, help="the apc-shelf-scene-0000 folder")
    p.add_argument("dst", type=Path, help="capture folder to write (must not exist)")
    p.add_argument("--max-depth", type=float, default=1.0, help="mask: farthest depth kept, metres (default 1.0)")
    a = p.parse_args(argv)
    print(convert_apc(a.src, a.dst, max_depth_m=a.max_depth))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
