"""Per-frame 2D features: CLIP per mask at three levels (as index maps), DINO dense maps."""

from __future__ import annotations

import numpy as np

from ..types import LEVELS


def index_map(masks: np.ndarray, scores: np.ndarray | None = None) -> np.ndarray:
    """int16 (H, W): for each pixel the index of the covering mask, -1 where none.

    Where masks overlap, the smallest one wins (it is the more specific region); vectorised by
    painting masks from largest to smallest.
    """
    m = len(masks)
    out = np.full(masks.shape[1:], -1, np.int16)
    if m == 0:
        return out
    order = np.argsort(-masks.reshape(m, -1).sum(1), kind="stable")
    for i in order:  # M is at most a few hundred; each step is one vectorised assignment
        out[masks[i]] = i
    return out


def downsample_index(seg: np.ndarray, stride: int) -> np.ndarray:
    """Nearest (centre-pixel) downsampling of an index map by an integer stride."""
    if stride == 1:
        return seg
    off = stride // 2
    return seg[off::stride, off::stride][: seg.shape[0] // stride, : seg.shape[1] // stride]


def upsample_dense(feat: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Bilinear resize of (h, w, D) features to (H, W, D) = size[::-1]... size is (w, h)."""
    import cv2

    w, h = size
    if feat.shape[:2] == (h, w):
        return feat.astype(np.float32)
    d = feat.shape[2]
    chunks = [cv2.resize(np.ascontiguousarray(feat[:, :, i:i + 128], np.float32), (w, h), interpolation=cv2.INTER_LINEAR)
              for i in range(0, d, 128)]  # OpenCV resizes at most 128 channels at once
    chunks = [c[:, :, None] if c.ndim == 2 else c for c in chunks]
    return np.concatenate(chunks, axis=2)


def level_maps(kept_masks: dict[str, np.ndarray], stride: int) -> dict[str, np.ndarray]:
    return {lv: downsample_index(index_map(kept_masks[lv]), stride) for lv in LEVELS}
