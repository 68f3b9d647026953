"""Three-level automatic mask generation (LangSplat style) and per-level de-duplication.

Automatic mask generation (AMG) prompts a promptable segmenter (SAM) with every point of a regular
grid (32 x 32 by default), one foreground point per prompt, and keeps all three multimask outputs:
output 0 becomes level ``subpart``, 1 ``part`` and 2 ``whole`` (SAM's three multimask tokens, in
LangSplat's order). Each level is then de-duplicated on its own (:func:`dedup_masks`).

The segmenter is reached only through a :data:`MaskDecoder` callable, so the torch and the ONNX SAM
plugins (and tests) share this generator::

    decoder(points: float32 (B, 2) xy pixels) -> (logits float32 (B, 3, H, W), iou_pred float32 (B, 3))

``logits`` are the mask logits at the image size (mask = logits > ``mask_threshold``) and
``iou_pred`` the model's predicted IoU of each of the three outputs.

De-duplication comes in two implementations with identical results: :func:`dedup_masks` (bit-packed
rows, a compiled pairwise popcount kernel that skips rows and words outside the pair's common
bounding box; or a float matmul) and :func:`dedup_masks_reference`, a deliberately plain per-pair
Python loop kept as the test oracle and the benchmark baseline (it is what makes the published
preprocessing take minutes per image).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import numpy as np
from pydantic import Field

from .errors import ShapeError
from .registry import PluginOptions
from .types import LEVELS, LevelMasks, MaskSet, check_shape

#: decoder(points float32 (B, 2) xy pixels) -> (logits float32 (B, 3, H, W), iou_pred float32 (B, 3))
MaskDecoder = Callable[[np.ndarray], "tuple[np.ndarray, np.ndarray]"]


class DedupOptions(PluginOptions):
    """Per-level de-duplication thresholds (LangSplat's values are the defaults)."""

    score_thresh: float = Field(0.7, ge=0.0, le=1.0, description="drop masks whose score (stability x predicted IoU) is not above this (default 0.7)")
    iou_thresh: float = Field(0.8, ge=0.0, le=1.0, description="drop a mask whose IoU with a higher-scored mask of the same level is above this (default 0.8)")
    inner_thresh: float = Field(0.5, gt=0.0, le=1.0, description="containment: the enclosing mask must have less than this fraction of its area covered by the inner one (default 0.5)")
    contain_thresh: float = Field(0.85, gt=0.0, le=1.0, description="containment: a mask with at least this fraction of its area inside another mask counts as inside it (default 0.85)")


class AmgOptions(PluginOptions):
    """Automatic mask generation from a point grid (defaults follow LangSplat's SAM settings)."""

    points_per_side: int = Field(32, ge=1, le=128, description="grid of points_per_side^2 single-point prompts (default 32)")
    points_per_batch: int = Field(64, ge=1, description="prompts decoded per decoder call; lower it to save memory (default 64)")
    mask_threshold: float = Field(0.0, description="logit threshold that turns logits into a mask (SAM: 0.0)")
    pred_iou_thresh: float = Field(0.7, ge=0.0, le=1.0, description="drop outputs whose predicted IoU is below this (default 0.7)")
    stability_thresh: float = Field(0.85, ge=0.0, le=1.0, description="drop outputs whose stability score is below this (default 0.85)")
    stability_offset: float = Field(1.0, ge=0.0, description="logit offset of the stability score: IoU of the masks at threshold +- offset (SAM: 1.0)")
    min_area: int = Field(100, ge=0, description="drop masks with fewer pixels than this (default 100)")
    dedup: DedupOptions = Field(default_factory=DedupOptions, description="per-level de-duplication thresholds")


# --------------------------------------------------------------------------------------- AMG ----

def point_grid(points_per_side: int, height: int, width: int) -> np.ndarray:
    """Grid prompt points: float32 (n*n, 2) xy pixel coordinates at the cell centres, row-major."""
    offset = 1.0 / (2 * points_per_side)
    ticks = np.linspace(offset, 1.0 - offset, points_per_side)
    gx, gy = np.meshgrid(ticks * width, ticks * height)
    return np.stack([gx.ravel(), gy.ravel()], axis=1).astype(np.float32)


def stability_scores(logits: np.ndarray, mask_threshold: float, offset: float) -> np.ndarray:
    """IoU of the masks at ``threshold + offset`` and ``threshold - offset``; shape logits.shape[:-2].

    The high-threshold mask is a subset of the low one, so the IoU is a ratio of pixel counts.
    """
    flat = logits.reshape(*logits.shape[:-2], -1)
    high = np.count_nonzero(flat > (mask_threshold + offset), axis=-1)
    low = np.count_nonzero(flat > (mask_threshold - offset), axis=-1)
    return np.where(low > 0, high / np.maximum(low, 1), 0.0).astype(np.float32)


def generate_masks(decoder: MaskDecoder, height: int, width: int, options: AmgOptions | None = None) -> MaskSet:
    """Run AMG over the point grid and de-duplicate each level; returns a validated MaskSet.

    Per output: keep it when predicted IoU >= ``pred_iou_thresh``, stability >= ``stability_thresh``
    and area >= ``min_area``; its score is stability x predicted IoU. Levels are then de-duplicated
    with :func:`dedup_masks` (scores sorted descending in the result).
    """
    opt = options or AmgOptions()
    points = point_grid(opt.points_per_side, height, width)
    kept: dict[str, list[np.ndarray]] = {lv: [] for lv in LEVELS}
    kept_scores: dict[str, list[np.ndarray]] = {lv: [] for lv in LEVELS}
    for start in range(0, len(points), opt.points_per_batch):
        batch = points[start:start + opt.points_per_batch]
        logits, iou = decoder(batch)
        b = len(batch)
        check_shape("decoder logits", logits, (b, 3, height, width))
        check_shape("decoder iou_pred", iou, (b, 3))
        stab = stability_scores(logits, opt.mask_threshold, opt.stability_offset)
        masks = logits > opt.mask_threshold
        area = masks.reshape(b, 3, -1).sum(axis=-1)
        ok = (iou >= opt.pred_iou_thresh) & (stab >= opt.stability_thresh) & (area >= max(opt.min_area, 1))
        score = (stab * iou).astype(np.float32)
        for k, level in enumerate(LEVELS):
            sel = ok[:, k]
            if sel.any():
                kept[level].append(masks[sel, k])
                kept_scores[level].append(score[sel, k])
    levels: dict[str, LevelMasks] = {}
    for level in LEVELS:
        if kept[level]:
            m = np.concatenate(kept[level])
            s = np.concatenate(kept_scores[level])
        else:
            m = np.zeros((0, height, width), bool)
            s = np.zeros((0,), np.float32)
        idx = dedup_masks(m, s, opt.dedup)
        levels[level] = LevelMasks(masks=m[idx], scores=np.clip(s[idx], 0.0, 1.0).astype(np.float32))
    return MaskSet(levels=levels).validate(height, width)


# ----------------------------------------------------------------------------- de-duplication ----
#
# Rules shared by both implementations (inputs: masks bool (M, H, W), scores (M,)):
#   1. candidates: masks with at least one pixel and score > score_thresh;
#   2. rank candidates by score, descending (ties: lower index first);
#   3. IoU rule: a candidate is dropped when its IoU with ANY higher-ranked candidate exceeds
#      iou_thresh (the "matrix" NMS of LangSplat: suppressed masks still suppress, which makes the
#      rule a pure function of the pairwise matrix, hence vectorisable);
#   4. containment rule: candidate s is dropped when some other candidate b contains it:
#      inter(s, b) >= contain_thresh * area(s) and inter(s, b) < inner_thresh * area(b), whatever
#      their scores (the finer duplicate inside a mask of the same level goes);
#   5. result: indices of the surviving masks into the input, in rank order.
# Comparisons are written identically in both (same float64 expressions on the same integers),
# so the results are equal, not just close.


def _check_dedup_inputs(masks: np.ndarray, scores: np.ndarray) -> None:
    if masks.ndim != 3 or masks.dtype != np.bool_:
        raise ShapeError(f"masks: expected bool (M, H, W), got {masks.dtype} {masks.shape}")
    check_shape("scores", scores, (masks.shape[0],))


def _candidates(masks: np.ndarray, scores: np.ndarray, score_thresh: float) -> np.ndarray:
    nonempty = masks.reshape(masks.shape[0], masks.shape[1] * masks.shape[2]).any(axis=1)
    cand = np.flatnonzero(nonempty & (np.asarray(scores, np.float64) > score_thresh))
    order = np.argsort(-np.asarray(scores, np.float64)[cand], kind="stable")
    return cand[order]


def dedup_masks_reference(masks: np.ndarray, scores: np.ndarray, options: DedupOptions | None = None) -> np.ndarray:
    """Plain per-pair Python loop (the oracle); same contract as :func:`dedup_masks`."""
    opt = options or DedupOptions()
    _check_dedup_inputs(masks, scores)
    cand = _candidates(masks, scores, opt.score_thresh)
    n = len(cand)
    dropped = [False] * n
    for a in range(n):
        for b in range(a + 1, n):
            ma, mb = masks[cand[a]], masks[cand[b]]
            inter = int(np.logical_and(ma, mb).sum())
            union = int(np.logical_or(ma, mb).sum())
            area_a, area_b = int(ma.sum()), int(mb.sum())
            if inter / union > opt.iou_thresh:
                dropped[b] = True  # a ranks higher
            if inter >= opt.contain_thresh * area_a and inter < opt.inner_thresh * area_b:
                dropped[a] = True  # a lies inside b
            if inter >= opt.contain_thresh * area_b and inter < opt.inner_thresh * area_a:
                dropped[b] = True  # b lies inside a
    return np.array([cand[k] for k in range(n) if not dropped[k]], dtype=np.int64)


def dedup_masks(
    masks: np.ndarray,
    scores: np.ndarray,
    options: DedupOptions | None = None,
    method: Literal["packed", "matmul"] = "packed",
) -> np.ndarray:
    """Indices (K,) int64 of the masks kept by the de-duplication rules above, in rank order.

    masks: bool (M, H, W); scores: (M,) float. ``method`` picks how the (M, M) intersection counts
    are computed: ``packed`` (bit-packed rows, compiled popcount over the pair's common bounding
    box; fastest) or ``matmul`` (float32 matrix product of the flattened masks).
    """
    opt = options or DedupOptions()
    _check_dedup_inputs(masks, scores)
    cand = _candidates(masks, scores, opt.score_thresh)
    if len(cand) <= 1:
        return cand.astype(np.int64)
    sub = masks[cand]
    inter = pairwise_intersections(sub, method=method).astype(np.float64)
    area = np.diag(inter).copy()
    union = area[:, None] + area[None, :] - inter
    iou = inter / union
    n = len(cand)
    higher = np.triu(np.ones((n, n), bool), k=1)  # [a, b]: a ranks above b
    drop_iou = ((iou > opt.iou_thresh) & higher).any(axis=0)
    # inside[s, b]: s lies inside b (rows: inner mask, columns: enclosing mask)
    inside = (inter >= opt.contain_thresh * area[:, None]) & (inter < opt.inner_thresh * area[None, :])
    np.fill_diagonal(inside, False)
    drop_inner = inside.any(axis=1)
    return cand[~(drop_iou | drop_inner)].astype(np.int64)


def pairwise_intersections(masks: np.ndarray, method: Literal["packed", "matmul"] = "packed") -> np.ndarray:
    """int64 (M, M) pixel counts of ``masks[i] & masks[j]`` (diagonal = areas). masks: bool (M, H, W)."""
    if masks.ndim != 3 or masks.dtype != np.bool_:
        raise ShapeError(f"masks: expected bool (M, H, W), got {masks.dtype} {masks.shape}")
    m, h, _ = masks.shape
    if m == 0:
        return np.zeros((0, 0), np.int64)
    if method == "matmul":
        flat = masks.reshape(m, -1).astype(np.float32)
        # float32 counts are exact below 2^24 pixels (a 4096x4096 image)
        return np.rint(flat @ flat.T).astype(np.int64)
    if method != "packed":
        raise ValueError(f"unknown method {method!r}; use 'packed' or 'matmul'")
    packed = np.packbits(masks, axis=2, bitorder="little")
    pad = (-packed.shape[2]) % 8
    if pad:
        packed = np.pad(packed, ((0, 0), (0, 0), (0, pad)))
    words = np.ascontiguousarray(packed).view(np.uint64)  # (M, H, ceil(W/64))
    rows = np.asarray(masks.any(axis=2))
    cols = np.asarray(words.any(axis=1))
    r0 = rows.argmax(axis=1).astype(np.int64)
    r1 = (h - rows[:, ::-1].argmax(axis=1)).astype(np.int64)
    w0 = cols.argmax(axis=1).astype(np.int64)
    w1 = (words.shape[2] - cols[:, ::-1].argmax(axis=1)).astype(np.int64)
    return _packed_kernel()(words, r0, r1, w0, w1)


def _packed_kernel():
    """The compiled pairwise popcount kernel; numba stays a lazy import of this module."""
    from ._dedup_kernel import pairwise_popcount

    return pairwise_popcount
