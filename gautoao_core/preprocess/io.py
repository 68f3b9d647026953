"""Preprocess outputs in the run folder, and their reader (used by reconstruction and queries).

Layout of ``RUN/preprocess/``::

    frames.json              :class:`~.records.FramesIndex`: per frame index, name, used, reason,
                             n_masks; levels, clip_dim, dino_dim, feature_stride,
                             feature_size [w, h], mask_stride, theta_d, models
    report.json / report.md  :class:`~.records.PreprocessReport`: every mask of every frame: level,
                             area, R_d, fraction inside the object, kept or dropped and why
    masks/<name>.png         uint8 0/255 object+gripper mask at image size (pixels rigid in E)
    features/<name>.npz      per frame, at image size / feature_stride (index maps: / mask_stride):
                               seg_<level>  int16 (h r, w r), r = feature_stride / mask_stride: index of
                                            the mask covering the pixel, -1 none
                               emb_<level>  float16 (M, clip_dim): L2-normalised CLIP embedding per mask
                               dino         float16 (h, w, dino_dim): DINO features (bilinear upsampled;
                                            projected on the capture's top ``dino_pca_dim`` principal
                                            components when that option is set, basis in dino_pca.npz)
                               key          the cache key (frame content + model identities + options)

Per-pixel CLIP features are stored as index maps plus one embedding per mask (what LangSplat's
preprocessing also keeps): exact, and ~100x smaller than dense 512-d maps.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..cachefile import UNREADABLE, npz_arrays, read_cache
from ..errors import CaptureError
from ..types import LEVELS
from .records import FramesIndex

FRAMES_JSON = FramesIndex.FILE


@dataclass
class FrameFeatures:
    """One frame's features. seg: level -> int16 (h r, w r) (r = feature_stride / mask_stride); emb: level ->
    float32 (M, Dc); dino (h, w, Dd)."""

    seg: dict[str, np.ndarray]
    emb: dict[str, np.ndarray]
    dino: np.ndarray

    def clip_dense(self, level: str) -> np.ndarray:
        """float32 (h r, w r, Dc) per-pixel CLIP features of ``level`` at the index maps' size (zeros where no mask)."""
        seg, emb = self.seg[level], self.emb[level]
        out = np.zeros(seg.shape + (emb.shape[1],), np.float32)
        has = seg >= 0
        out[has] = emb[seg[has]]
        return out


def save_frame_features(path: Path, seg: dict[str, np.ndarray], emb: dict[str, np.ndarray], dino: np.ndarray,
                        key: str) -> None:
    import io

    from ..capture import atomic_write_bytes

    arrays: dict[str, Any] = {"key": np.array(key), "dino": dino.astype(np.float16)}
    for lv in LEVELS:
        arrays[f"seg_{lv}"] = seg[lv].astype(np.int16)
        arrays[f"emb_{lv}"] = emb[lv].astype(np.float16)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue(), durable=False)


def cached_key(path: Path) -> str | None:
    """The cache key stored in a features file, or None if absent or damaged (every array is read,
    so a damaged one is found here and recomputed, not later by the reconstruct stage)."""
    names = ["key", "dino", *(f"{p}_{lv}" for lv in LEVELS for p in ("seg", "emb"))]
    z = read_cache(path, lambda p: npz_arrays(p, *names))
    return None if z is None else str(z["key"])


def load_frame_features(preprocess_dir: str | Path, name: str) -> FrameFeatures:
    path = Path(preprocess_dir) / "features" / f"{name}.npz"
    try:
        z = npz_arrays(path, "dino", *(f"{p}_{lv}" for lv in LEVELS for p in ("seg", "emb")))
    except UNREADABLE as exc:
        raise CaptureError(f"{path}: missing or corrupt preprocess output ({exc}); re-run the preprocess stage") from None
    return FrameFeatures({lv: z[f"seg_{lv}"] for lv in LEVELS},
                         {lv: z[f"emb_{lv}"].astype(np.float32) for lv in LEVELS}, z["dino"].astype(np.float32))


def load_frames_index(preprocess_dir: str | Path) -> FramesIndex:
    """``frames.json`` of a preprocess folder; GautoaoError when it is missing or does not read."""
    return FramesIndex.read(Path(preprocess_dir) / FRAMES_JSON)


def load_object_mask(preprocess_dir: str | Path, name: str) -> np.ndarray:
    from ..capture import read_png

    return read_png(Path(preprocess_dir) / "masks" / f"{name}.png", color=False) > 127
