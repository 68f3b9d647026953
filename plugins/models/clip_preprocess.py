"""Per-mask CLIP input, shared by every CLIP plugin (LangSplat's recipe).

For each mask: black out everything outside it, crop to its bounding box, pad to a square with
black (the crop centred), resize to the model's input size, scale to [0, 1] and normalise with
CLIP's mean and std. An empty mask gives an all-black input (normalised).
"""

from __future__ import annotations

import numpy as np

from gautoao_core.errors import ShapeError

#: OpenAI CLIP normalisation (also used by OpenCLIP's LAION models), RGB order.
CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)


def mask_crop(rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """uint8 (L, L, 3): the masked cut-out of ``rgb`` in its box, centred on a black square."""
    ys, xs = np.nonzero(mask)
    if ys.size == 0:
        return np.zeros((1, 1, 3), np.uint8)
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    crop = np.where(mask[y0:y1, x0:x1, None], rgb[y0:y1, x0:x1], 0).astype(np.uint8)
    h, w = crop.shape[:2]
    side = max(h, w)
    square = np.zeros((side, side, 3), np.uint8)
    oy, ox = (side - h) // 2, (side - w) // 2
    square[oy:oy + h, ox:ox + w] = crop
    return square


def normalise(images: np.ndarray, mean=CLIP_MEAN, std=CLIP_STD) -> np.ndarray:
    """uint8 (..., S, S, 3) -> float32 (..., 3, S, S), (x/255 - mean) / std."""
    x = images.astype(np.float32) / 255.0
    x = (x - np.asarray(mean, np.float32)) / np.asarray(std, np.float32)
    return np.ascontiguousarray(np.moveaxis(x, -1, -3))


def mask_batch(rgb: np.ndarray, masks: np.ndarray, size: int = 224, mean=CLIP_MEAN, std=CLIP_STD) -> np.ndarray:
    """float32 (M, 3, size, size) model inputs for masks bool (M, H, W) of rgb uint8 (H, W, 3)."""
    import cv2

    if masks.ndim != 3 or masks.shape[1:] != rgb.shape[:2]:
        raise ShapeError(f"masks: expected bool (M, {rgb.shape[0]}, {rgb.shape[1]}), got {masks.shape}")
    out = np.empty((masks.shape[0], size, size, 3), np.uint8)
    for k, mask in enumerate(masks):
        sq = mask_crop(rgb, mask)
        interp = cv2.INTER_AREA if sq.shape[0] > size else cv2.INTER_LINEAR
        out[k] = cv2.resize(sq, (size, size), interpolation=interp)
    return normalise(out, mean, std)
