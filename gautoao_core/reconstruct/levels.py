"""The fit's views at one resolution (a level): targets, cameras and crop boxes, and their coarse
copies for coarse-to-fine fitting (``reconstruct.fit.coarse``).

A coarse level of factor f averages each f x f block of pixels (the last ``H % f`` rows and
``W % f`` columns are dropped). In the rasteriser's convention pixel (u, v) spans [u, u+1) x
[v, v+1), so coarse pixel i covers fine pixels f i .. f i + f - 1 exactly and the intrinsics scale
by 1/f: fx, fy, cx, cy all divide by f. Masks and the background band become coverage fractions;
depth is the mean of the block's masked pixels with a reading (0 where there is none), so a
silhouette block does not mix object and table depths.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass
class Level:
    """The loss targets at one resolution, V views of H x W (torch float32 tensors).

    rgb (V, H, W, 3); depth, mask (V, H, W, 1); Ks (V, 3, 3) in the rasteriser's convention;
    boxes int (V, 4) crop boxes (x0, y0, x1, y1, half-open); band (V, H, W, 1), bg (1, H, W, 3) and
    bg_seen bool (1, H, W, 1) or None; factor: fine pixels per coarse pixel along each side.
    """

    rgb: Any
    depth: Any
    mask: Any
    Ks: Any
    boxes: np.ndarray
    band: Any = None
    bg: Any = None
    bg_seen: Any = None
    factor: int = 1

    def coarse(self, f: int) -> Level:
        """This level at 1/f of its size (module docstring)."""
        import torch

        def t(a: np.ndarray) -> Any:
            return torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32))

        mask = self.mask.numpy()
        depth = self.depth.numpy()
        w_depth = mask * (depth > 0)
        d_sum, w_sum = block_sum(depth * w_depth, f), block_sum(w_depth, f)
        h, w = mask.shape[1] // f, mask.shape[2] // f
        return Level(
            rgb=t(block_mean(self.rgb.numpy(), f)),
            depth=t(np.where(w_sum > 0, d_sum / np.maximum(w_sum, 1e-12), 0.0)),
            mask=t(block_mean(mask, f)),
            Ks=scale_intrinsics(self.Ks, f),
            boxes=scale_boxes(self.boxes, f, w, h),
            band=None if self.band is None else t(block_mean(self.band.numpy(), f)),
            bg=None if self.bg is None else t(block_mean(self.bg.numpy(), f)),
            # a coarse pixel's background is known when all of its fine pixels' are
            bg_seen=None if self.bg_seen is None else torch.from_numpy(block_mean(self.bg_seen.numpy(), f) == 1),
            factor=self.factor * f)


def block_sum(a: np.ndarray, f: int) -> np.ndarray:
    """(V, H, W, ...) -> float64 (V, H // f, W // f, ...): sums over f x f blocks."""
    V, H, W = a.shape[:3]
    h, w = H // f, W // f
    return a[:, :h * f, :w * f].reshape(V, h, f, w, f, *a.shape[3:]).sum(axis=(2, 4), dtype=np.float64)


def block_mean(a: np.ndarray, f: int) -> np.ndarray:
    """(V, H, W, ...) -> float32 (V, H // f, W // f, ...): means over f x f blocks."""
    return (block_sum(a, f) / (f * f)).astype(np.float32)


def scale_intrinsics(Ks: Any, f: int) -> Any:
    """(V, 3, 3) rasteriser-convention intrinsics for images 1/f the size (fx, fy, cx, cy / f)."""
    out = Ks.clone()
    out[:, :2] /= f
    return out


def scale_boxes(boxes: np.ndarray, f: int, width: int, height: int) -> np.ndarray:
    """int (V, 4) boxes (x0, y0, x1, y1) on the 1/f image of ``width`` x ``height``: the coarse
    pixels any part of each box falls in."""
    out = np.empty_like(boxes)
    out[:, 0] = np.minimum(boxes[:, 0] // f, width - 1)
    out[:, 1] = np.minimum(boxes[:, 1] // f, height - 1)
    out[:, 2] = np.minimum(-(-boxes[:, 2] // f), width)
    out[:, 3] = np.minimum(-(-boxes[:, 3] // f), height)
    out[:, 2] = np.maximum(out[:, 2], out[:, 0] + 1)
    out[:, 3] = np.maximum(out[:, 3], out[:, 1] + 1)
    return out
