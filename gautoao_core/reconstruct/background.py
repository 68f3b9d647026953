"""The static scene behind the held object, estimated per pixel from the frames (the camera does not
move): what the fit composites its renders over with the background 'static'."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .views import dilate_masks

#: Frame-pixel values per chunk of the background median (x 3 channels, float32: about 100 MB).
PIXEL_CHUNK = 8_000_000


def nan_median_frames(vals: np.ndarray, count: np.ndarray) -> np.ndarray:
    """np.nanmedian(vals, axis=0) for (V, P, C) values whose NaNs mark missing frames, given the
    (P,) number of frames present (>= 1, the same for every channel). One sort along the frames
    (NaN sorts last) and the middle one or two values: nanmedian's generic path masks and
    re-sorts and took most of the fit's setup time."""
    s = np.sort(vals, axis=0)
    lo = ((count - 1) // 2)[None, :, None]
    hi = (count // 2)[None, :, None]
    lo, hi = (np.broadcast_to(i, (1, *vals.shape[1:])) for i in (lo, hi))
    return 0.5 * (np.take_along_axis(s, lo, 0)[0] + np.take_along_axis(s, hi, 0)[0])


@dataclass
class StaticBackground:
    """The scene behind the held object as a static camera sees it: rgb (H, W, 3) float32 and
    valid (H, W) bool (pixels seen clear of the object in enough frames to take a median).

    agreement: the fraction of the pixels clear in enough frames whose frames agree; static: False
    when that fraction is below the capture-level bar (the camera moved), and then nothing is valid."""

    rgb: np.ndarray
    valid: np.ndarray
    n_frames: int
    agreement: float = 1.0
    static: bool = True
    #: (H, W) bool: pixels whose colour the fit learned (reconstruct.fit.background.learn_unseen), or None
    learned: np.ndarray | None = None

    @classmethod
    def estimate(cls, rgb: np.ndarray, mask: np.ndarray, clearance_px: int, min_frames: int = 3,
                 max_spread: float = 0.04, min_agreement: float = 0.0) -> StaticBackground:
        """Per-pixel median of ``rgb`` (V, H, W, 3) over the frames whose mask, grown by
        ``clearance_px``, leaves the pixel clear; valid where at least ``min_frames`` frames do and
        those frames agree (median absolute deviation <= ``max_spread``, mean over
        the channels). The object moves and the camera does not, so each pixel of the scene behind
        it is clear in most frames; where the frames disagree (a camera that moved, as in captures
        converted from a moving-camera data set) the background is not static and stays unknown.
        When fewer than ``min_agreement`` of the clear pixels agree, that is taken as the whole
        camera having moved (a pixel-wise check alone keeps the regions that merely look alike in
        every frame), and no pixel is valid."""
        clear = ~dilate_masks(mask, clearance_px)
        n = clear.sum(0)
        valid = n >= max(1, int(min_frames))
        bg = np.zeros(rgb.shape[1:], np.float32)
        if valid.any():
            idx = np.flatnonzero(valid)
            med = np.zeros((len(idx), rgb.shape[-1]), np.float32)
            spread = np.zeros(len(idx), np.float32)
            flat_rgb, flat_clear = rgb.reshape(len(rgb), -1, rgb.shape[-1]), clear.reshape(len(rgb), -1)
            step = max(1, PIXEL_CHUNK // len(rgb))  # pixels per chunk: bounds the NaN-padded copy's memory
            for a in range(0, len(idx), step):
                sel = idx[a:a + step]
                # NaN = the frames in which the pixel is not clear
                vals = np.where(flat_clear[:, sel, None], flat_rgb[:, sel], np.nan).astype(np.float32)
                count = n.reshape(-1)[sel]
                med[a:a + step] = nan_median_frames(vals, count)
                spread[a:a + step] = nan_median_frames(np.abs(vals - med[None, a:a + step]), count).mean(-1)
            agree = spread <= max_spread
            agreement = float(agree.mean())
            if agreement < min_agreement:
                return cls(bg, np.zeros_like(valid), len(rgb), agreement, static=False)
            valid.flat[idx[~agree]] = False
            bg[valid] = med[agree]
            return cls(bg, valid, len(rgb), agreement)
        return cls(bg, valid, len(rgb))

    def composite(self, colors: np.ndarray, alphas: np.ndarray) -> np.ndarray:
        """Renders over black (..., H, W, 3) with alphas (..., H, W, 1) composited over the
        background where it is known (unchanged elsewhere)."""
        v = self.valid[..., None]
        return np.where(v, colors + (1.0 - alphas) * self.rgb, colors)
