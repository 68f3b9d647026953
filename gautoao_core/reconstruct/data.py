"""Loading the frames a reconstruction uses: images, depth, masks and poses at fit resolution."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..capture import Capture, read_png
from ..errors import GautoaoError
from ..preprocess.records import FramesIndex
from ..types import Intrinsics


@dataclass
class Views:
    """V frames at the fit resolution H x W.

    rgb float32 (V, H, W, 3) in [0, 1]; depth float32 (V, H, W) metres (0 = none); mask bool
    (V, H, W) pixels rigid in E; T_E_C float64 (V, 4, 4) camera poses in E (OpenCV axes);
    intrinsics at the fit resolution; indices/names of the capture frames.
    """

    rgb: np.ndarray
    depth: np.ndarray
    mask: np.ndarray
    T_E_C: np.ndarray
    intrinsics: Intrinsics
    indices: list[int]
    names: list[str]

    def __len__(self) -> int:
        return len(self.indices)

    @property
    def width(self) -> int:
        return self.intrinsics.width

    @property
    def height(self) -> int:
        return self.intrinsics.height

    def subset(self, keep: list[int]) -> Views:
        """The views at positions ``keep`` (positions in this object, not capture indices)."""
        return Views(self.rgb[keep], self.depth[keep], self.mask[keep], self.T_E_C[keep], self.intrinsics,
                     [self.indices[k] for k in keep], [self.names[k] for k in keep])


def preprocess_frames(preprocess_dir: Path | None) -> FramesIndex | None:
    """``frames.json`` of a preprocess folder, or None when there is none."""
    if preprocess_dir is None or not (preprocess_dir / FramesIndex.FILE).exists():
        return None
    return FramesIndex.read(preprocess_dir / FramesIndex.FILE)


def used_indices(cap: Capture, preprocess_dir: Path | None) -> list[int]:
    """Capture frames to reconstruct from: those marked used in frames.json, else all."""
    meta = preprocess_frames(preprocess_dir)
    if meta is None:
        return list(range(len(cap)))
    used = [f.index for f in meta.used()]
    bad = [i for i in used if not 0 <= i < len(cap)]
    if bad:
        raise GautoaoError(f"{preprocess_dir}/frames.json names frames {bad} the capture does not have ({len(cap)} frames)")
    if not used:
        raise GautoaoError(f"{preprocess_dir}/frames.json marks every frame unused (reasons: "
                           f"{sorted({f.reason for f in meta.frames})}); lower preprocess.theta_d or recapture")
    return used


def load_mask(cap: Capture, i: int, masks_dir: Path | None) -> np.ndarray:
    """bool HxW mask of frame i: preprocess mask, else the capture's mask, else labels > 0."""
    name = cap.frames[i].name
    if masks_dir is not None and (masks_dir / f"{name}.png").exists():
        return read_png(masks_dir / f"{name}.png", color=False) > 127
    m = cap.load_mask(i)
    if m is not None:
        return m
    lab = cap.load_labels(i)
    if lab is not None:
        return lab > 0
    raise GautoaoError(f"frame {name} has no mask (no preprocess/masks/{name}.png, no capture mask, no labels); "
                       "run the preprocess stage first")


def load_views(cap: Capture, indices: list[int], *, masks_dir: Path | None = None, downscale: int = 1,
               T_E_C: np.ndarray | None = None) -> Views:
    """Read frames ``indices`` at image size / ``downscale``; poses from the capture unless given."""
    import cv2

    intr = cap.intrinsics
    W, H = intr.width // downscale, intr.height // downscale
    fit_intr = intr.scaled(W, H) if downscale > 1 else intr
    rgbs, depths, masks = [], [], []
    for i in indices:
        rgb = cap.load_rgb(i)
        depth = cap.load_depth(i)
        mask = load_mask(cap, i, masks_dir)
        if downscale > 1:
            rgb = cv2.resize(rgb, (W, H), interpolation=cv2.INTER_AREA)
            depth = cv2.resize(depth, (W, H), interpolation=cv2.INTER_NEAREST_EXACT)
            mask = cv2.resize(mask.astype(np.uint8), (W, H), interpolation=cv2.INTER_NEAREST_EXACT) > 0
        rgbs.append(rgb.astype(np.float32) / 255.0)
        depths.append(np.nan_to_num(depth, nan=0.0).astype(np.float32))
        masks.append(mask)
    poses = np.stack([cap.pose(i) for i in indices]) if T_E_C is None else np.asarray(T_E_C, np.float64)
    return Views(np.stack(rgbs), np.stack(depths), np.stack(masks), poses, fit_intr, list(indices),
                 [cap.frames[i].name for i in indices])
