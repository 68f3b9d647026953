"""LERF / LangSplat relevancy and the 2D evaluation protocol of LangSplat.

Relevancy of a feature phi for a query embedding q against canonical negatives n_1..n_K::

    r(phi) = min_k softmax(tau * [phi.q, phi.n_k])[0]        (tau = 10)

Because ``softmax([a, b])[0] = sigmoid(a - b)`` and the sigmoid is increasing, the minimum over
negatives is the pair with the *largest* negative similarity:
``r = sigmoid(tau * (phi.q - max_k phi.n_k))``. :func:`relevancy` computes that form (one matrix
product per side, no (N, K, 2) tensor); the literal softmax form is the oracle in the tests.

With ``alternatives`` (sets of negatives A_1..A_J) a feature must also beat every member of at least one
set: the hardest negative is ``max(max_k phi.n_k, min_j max_{a in A_j} phi.a)``. The two-stage query
uses it to ask that a part beat the object phrase *or* the object's other parts.

Features and text embeddings are L2-normalised first. A feature of zero norm (an empty pixel of a
render, a Gaussian no view saw) has no direction; its relevancy is defined as 0 so it never wins
an argmax.

The evaluation helpers follow LangSplat's published evaluation script (our own code):

* mIoU: per level, the relevancy map is blended with its mean-filtered self,
  ``0.5 * (mean_filter(r) + r)``; min-max normalised; thresholded (LangSplat maps to [-1, 1],
  clips to [0, 1] and keeps > 0.4, i.e. > 0.7 of the normalised range); the mask is cleaned by a
  7x7 majority filter (both filters scaled with the image width, :func:`scaled_kernel` and
  :func:`scaled_majority_radius`); the level whose blended map has the highest peak is scored.
* Localisation: per level, the mean-filtered map; the level with the highest peak is used; a hit
  when an argmax pixel lies inside a ground-truth box (inclusive).

LangSplat's filter is 30 x 30 px at about 1264 x 832; we use an odd kernel (29 by default) so the
filter has a centre pixel, and :func:`scaled_kernel` scales it for other resolutions. Its 7x7
majority window is scaled the same way: unscaled at 320 px it would be four times as wide relative
to the object and erase thin parts (a knife blade, a screwdriver tip) from every prediction.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ShapeError

#: The canonical negative phrases of LERF and LangSplat.
CANONICAL_NEGATIVES: tuple[str, ...] = ("object", "things", "stuff", "texture")
#: Softmax temperature of LERF/LangSplat (the "10" in softmax(10 * sims)).
TEMPERATURE = 10.0
#: Mean-filter size (px) used at LangSplat's full evaluation resolution.
DEFAULT_KERNEL = 29
#: Radius of LangSplat's majority ("smooth") filter at that resolution: a 7x7 window.
DEFAULT_MAJORITY_RADIUS = 3
#: Width (px) of the images that kernel was chosen for.
REFERENCE_WIDTH = 1264
#: Threshold on the min-max normalised map equivalent to LangSplat's 0.4 after mapping to [-1, 1].
DEFAULT_THRESHOLD = 0.7


def _is_torch(x: Any) -> bool:
    return type(x).__module__.startswith("torch")


def l2_normalise(x: Any, eps: float = 1e-12) -> Any:
    """Rows of ``x`` (..., D) divided by their L2 norm; zero rows stay zero. numpy or torch."""
    if _is_torch(x):
        n = x.norm(dim=-1, keepdim=True)
        return x / n.clamp_min(eps)
    x = np.asarray(x)
    n = np.linalg.norm(x, axis=-1, keepdims=True)
    return x / np.maximum(n, eps)


def relevancy(
    features: Any,
    positives: Any,
    negatives: Any,
    *,
    temperature: float = TEMPERATURE,
    chunk: int = 1 << 16,
    norms: Any = None,
    alternatives: Sequence[Any] = (),
) -> Any:
    """Relevancy of every feature for every positive query against the negatives.

    features: (..., D) per-Gaussian (N, D) or rendered (H, W, D), numpy or torch, any float dtype.
    positives: (D,) one query -> result (...); or (P, D) -> result (..., P).
    negatives: (K, D), K >= 1, e.g. the embeddings of :data:`CANONICAL_NEGATIVES`.
    chunk: rows processed at a time, which bounds the temporary memory (two (chunk, D) copies).
    norms: the L2 norms of the feature rows (shape ``features.shape[:-1]``) when the caller has them
    (a loaded scene caches them); None computes them.
    alternatives: sets (K_j, D), K_j >= 1, of which the feature must beat at least one entirely
    (module docstring); empty: the negatives alone.

    Returns float32 relevancy in (0, 1) of the same library as ``features`` (0 for zero-norm rows).
    """
    torch_mode = _is_torch(features)
    if not torch_mode:
        features = np.asarray(features)
    if torch_mode:
        import torch

        def to(a: Any) -> Any:
            return torch.as_tensor(a, dtype=torch.float32, device=features.device)
    else:
        def to(a: Any) -> Any:
            return np.asarray(a, dtype=np.float32)

    q = to(positives)
    single = q.ndim == 1
    q = q[None] if single else q
    n = to(negatives)
    d = features.shape[-1] if features.ndim >= 1 else -1
    if q.ndim != 2 or q.shape[1] != d:
        raise ShapeError(f"relevancy: positives must be (D,) or (P, D) with D={d}, got {tuple(q.shape)}")
    if n.ndim != 2 or n.shape[0] < 1 or n.shape[1] != d:
        raise ShapeError(f"relevancy: negatives must be (K, D) with K >= 1 and D={d}, got {tuple(n.shape)}")
    alts = [to(a) for a in alternatives]
    for a in alts:
        if a.ndim != 2 or a.shape[0] < 1 or a.shape[1] != d:
            raise ShapeError(f"relevancy: every alternative negative set must be (K, D) with K >= 1 and D={d}, "
                             f"got {tuple(a.shape)}")
    q, n = l2_normalise(q), l2_normalise(n)
    # one text matrix: positives, negatives, then the alternative sets, each a column range
    bounds = np.cumsum([q.shape[0] + n.shape[0]] + [a.shape[0] for a in alts]).tolist()
    if alts:
        n = torch.cat([n, *map(l2_normalise, alts)]) if torch_mode else np.concatenate([n, *map(l2_normalise, alts)])
    lead = tuple(features.shape[:-1])
    flat = features.reshape(-1, d)
    rows = flat.shape[0]
    out: Any = (torch.empty((rows, q.shape[0]), dtype=torch.float32, device=features.device) if torch_mode
                else np.empty((rows, q.shape[0]), dtype=np.float32))
    p = q.shape[0]
    texts = torch.cat([q, n]).T if torch_mode else np.concatenate([q, n]).T  # (D, P + K)
    for start in range(0, rows, max(1, int(chunk))):
        f = to(flat[start:start + chunk])
        # Normalise the similarities, not the features: one matmul and one norm pass per chunk.
        if norms is not None:
            norm = to(norms).reshape(-1)[start:start + chunk]
        else:
            norm = f.norm(dim=-1) if torch_mode else np.sqrt(np.einsum("ij,ij->i", f, f))
        sims = (f @ texts) / (norm.clamp_min(1e-12) if torch_mode else np.maximum(norm, 1e-12))[:, None]
        # hardest negative decides the min; in numpy a running maximum over the K columns, as a
        # reduction along the short last axis is ten times slower
        s_neg = _column_max(sims, p, bounds[0], torch_mode)
        if alts:
            s_alt = _column_max(sims, bounds[0], bounds[1], torch_mode)
            for lo, hi in zip(bounds[1:-1], bounds[2:], strict=True):
                s_j = _column_max(sims, lo, hi, torch_mode)
                s_alt = torch.minimum(s_alt, s_j) if torch_mode else np.minimum(s_alt, s_j)
            s_neg = torch.maximum(s_neg, s_alt) if torch_mode else np.maximum(s_neg, s_alt)
        z = temperature * (sims[:, :p] - s_neg[:, None])
        r = torch.sigmoid(z) if torch_mode else _sigmoid(z)
        r[norm <= 0] = 0.0
        out[start:start + chunk] = r
    out = out.reshape(*lead, q.shape[0])
    return out[..., 0] if single else out


def _column_max(sims: Any, lo: int, hi: int, torch_mode: bool) -> Any:
    """Row-wise maximum of columns lo..hi-1 of the similarities."""
    if torch_mode:
        return sims[:, lo:hi].amax(-1)
    return np.maximum.reduce([sims[:, j] for j in range(lo, hi)])


def _sigmoid(z: np.ndarray) -> np.ndarray:
    # Stable for large |z|: exp of a non-positive number only.
    e = np.exp(-np.abs(z))
    return np.where(z >= 0, 1.0 / (1.0 + e), e / (1.0 + e)).astype(np.float32)


# ------------------------------------------------------------------------- 2D protocol


def scaled_kernel(width: int, kernel: int = DEFAULT_KERNEL, reference_width: int = REFERENCE_WIDTH) -> int:
    """The mean-filter size for images ``width`` px wide: ``kernel`` scaled, odd, at least 1."""
    k = int(round(kernel * width / reference_width))
    return max(1, k if k % 2 == 1 else k + 1)


def scaled_majority_radius(width: int, radius: int = DEFAULT_MAJORITY_RADIUS,
                           reference_width: int = REFERENCE_WIDTH) -> int:
    """The majority-filter radius for images ``width`` px wide: LangSplat's 3 (a 7x7 window at
    about 1264 px) scaled like the mean filter, so thin parts survive at low resolution; >= 0."""
    return max(0, int(round(radius * width / reference_width)))


def _as_maps(x: Any, name: str) -> np.ndarray:
    a = np.asarray(x.detach().cpu().numpy() if _is_torch(x) else x, dtype=np.float32)
    if a.ndim not in (2, 3):
        raise ShapeError(f"{name}: expected a map (H, W) or a stack (L, H, W), got shape {a.shape}")
    return a


def mean_filter(relevancy_map: Any, kernel: int = DEFAULT_KERNEL) -> np.ndarray:
    """Box mean of size ``kernel`` (px) over (H, W) or each map of (L, H, W); borders reflected."""
    import cv2

    a = _as_maps(relevancy_map, "mean_filter")
    if kernel < 1:
        raise ShapeError(f"mean_filter: kernel must be >= 1 px, got {kernel}")
    if kernel == 1:
        return a.copy()
    if a.ndim == 2:
        return cv2.blur(a, (kernel, kernel), borderType=cv2.BORDER_REFLECT_101)
    return np.stack([cv2.blur(m, (kernel, kernel), borderType=cv2.BORDER_REFLECT_101) for m in a])


def blend_smooth(relevancy_map: Any, kernel: int = DEFAULT_KERNEL) -> np.ndarray:
    """LangSplat's mIoU smoothing: ``0.5 * (mean_filter(r) + r)``, keeps edges, damps speckle."""
    a = _as_maps(relevancy_map, "blend_smooth")
    return 0.5 * (mean_filter(a, kernel) + a)


def minmax_normalise(x: Any, eps: float = 1e-9) -> np.ndarray:
    """(x - min) / (max - min + eps) over the whole array (one map, any shape); a flat map becomes 0."""
    a = np.asarray(x.detach().cpu().numpy() if _is_torch(x) else x, dtype=np.float32)
    lo = float(np.min(a)) if a.size else 0.0
    hi = float(np.max(a)) if a.size else 0.0
    return ((a - lo) / (hi - lo + eps)).astype(np.float32)


def threshold_mask(normalised: Any, threshold: float = DEFAULT_THRESHOLD) -> np.ndarray:
    """bool mask ``normalised > threshold`` (threshold on the min-max normalised map)."""
    return np.asarray(normalised) > threshold


def majority_filter(mask: Any, radius: int = 3) -> np.ndarray:
    """Each pixel takes the majority value of its (2r+1)^2 window clipped to the image; ties -> False."""
    import cv2

    m = np.asarray(mask).astype(np.float32)
    if m.ndim != 2:
        raise ShapeError(f"majority_filter: expected a mask (H, W), got shape {m.shape}")
    if radius <= 0:
        return m > 0.5
    k = (2 * radius + 1, 2 * radius + 1)
    ones = cv2.boxFilter(m, -1, k, normalize=False, borderType=cv2.BORDER_CONSTANT)
    valid = cv2.boxFilter(np.ones_like(m), -1, k, normalize=False, borderType=cv2.BORDER_CONSTANT)
    return ones * 2.0 > valid + 1e-6


def predict_mask(relevancy_map: Any, kernel: int = DEFAULT_KERNEL, threshold: float = DEFAULT_THRESHOLD,
                 majority_radius: int = 3) -> np.ndarray:
    """One level's predicted mask (H, W) bool: blend-smooth, min-max, threshold, majority filter."""
    m = threshold_mask(minmax_normalise(blend_smooth(relevancy_map, kernel)), threshold)
    return majority_filter(m, majority_radius)


def mask_iou(pred: Any, gt: Any) -> float:
    """IoU of two bool masks of one shape; NaN when both are empty (skip such views)."""
    p, g = np.asarray(pred, bool), np.asarray(gt, bool)
    if p.shape != g.shape:
        raise ShapeError(f"mask_iou: masks differ in shape, {p.shape} vs {g.shape}")
    union = int(np.logical_or(p, g).sum())
    if union == 0:
        return float("nan")
    return float(np.logical_and(p, g).sum()) / union


def boxes_from_mask(mask: Any, per_component: bool = True, min_area: int = 1) -> np.ndarray:
    """Ground-truth boxes (B, 4) int ``(x0, y0, x1, y1)``, inclusive, of a bool mask (H, W).

    per_component: one box per 8-connected component (LERF's annotations box each instance, e.g.
    each blossom); components under ``min_area`` px are ignored. Empty mask -> (0, 4).
    """
    m = np.asarray(mask, bool)
    if m.ndim != 2:
        raise ShapeError(f"boxes_from_mask: expected a mask (H, W), got shape {m.shape}")
    if not m.any():
        return np.zeros((0, 4), dtype=np.int64)
    if not per_component:
        ys, xs = np.nonzero(m)
        return np.array([[xs.min(), ys.min(), xs.max(), ys.max()]], dtype=np.int64)
    import cv2

    n, _, stats, _ = cv2.connectedComponentsWithStats(m.astype(np.uint8), connectivity=8)
    out = [[x, y, x + w - 1, y + h - 1] for x, y, w, h, area in stats[1:n] if area >= min_area]
    return np.array(out, dtype=np.int64).reshape(-1, 4)


def argmax_pixels(score_map: np.ndarray) -> np.ndarray:
    """All (x, y) positions (M, 2) of the maximum of a map (H, W) (ties kept, as LangSplat does)."""
    ys, xs = np.nonzero(score_map == score_map.max())
    return np.stack([xs, ys], axis=1)


def point_in_boxes(points_xy: np.ndarray, boxes: np.ndarray) -> bool:
    """True when any point (M, 2) lies inside any box (B, 4) ``(x0, y0, x1, y1)`` (inclusive)."""
    p = np.asarray(points_xy).reshape(-1, 2)
    b = np.asarray(boxes).reshape(-1, 4)
    if not len(p) or not len(b):
        return False
    x0, x1 = np.minimum(b[:, 0], b[:, 2]), np.maximum(b[:, 0], b[:, 2])
    y0, y1 = np.minimum(b[:, 1], b[:, 3]), np.maximum(b[:, 1], b[:, 3])
    inside = ((p[:, None, 0] >= x0) & (p[:, None, 0] <= x1) & (p[:, None, 1] >= y0) & (p[:, None, 1] <= y1))
    return bool(inside.any())


@dataclass
class ViewScore:
    """Scores of one query in one view.

    iou: IoU of the chosen level's mask (NaN when GT and prediction are both empty).
    hit: localisation hit. iou_level / loc_level: the chosen level indices.
    level_iou: IoU of every level (L,). peak: the chosen level's smoothed peak relevancy.
    mask: the chosen level's predicted mask (H, W) bool. argmax_xy: the localisation point(s).
    """

    iou: float
    hit: bool
    iou_level: int
    loc_level: int
    level_iou: list[float]
    peak: float
    mask: np.ndarray
    argmax_xy: np.ndarray


def evaluate_view(
    relevancy_levels: Any,
    gt_mask: Any,
    boxes: Any = None,
    *,
    kernel: int = DEFAULT_KERNEL,
    threshold: float = DEFAULT_THRESHOLD,
    majority_radius: int = 3,
) -> ViewScore:
    """LangSplat's mIoU and localisation for one query in one view.

    relevancy_levels: (L, H, W) relevancy of the query at each level (or (H, W) for one level).
    gt_mask: (H, W) bool ground truth. boxes: (B, 4) GT boxes; default :func:`boxes_from_mask`.
    kernel: mean-filter size in px at this resolution (see :func:`scaled_kernel`).
    """
    r = _as_maps(relevancy_levels, "evaluate_view")
    r = r[None] if r.ndim == 2 else r
    g = np.asarray(gt_mask, bool)
    if g.shape != r.shape[1:]:
        raise ShapeError(f"evaluate_view: gt_mask is {g.shape}, relevancy maps are {r.shape[1:]}")
    b = boxes_from_mask(g) if boxes is None else np.asarray(boxes).reshape(-1, 4)
    blended = 0.5 * (mean_filter(r, kernel) + r)
    masks = [majority_filter(threshold_mask(minmax_normalise(m), threshold), majority_radius) for m in blended]
    ious = [mask_iou(m, g) for m in masks]
    li = int(np.argmax(blended.reshape(len(r), -1).max(1)))
    smooth = mean_filter(r, kernel)
    ll = int(np.argmax(smooth.reshape(len(r), -1).max(1)))
    pts = argmax_pixels(smooth[ll])
    return ViewScore(iou=ious[li], hit=point_in_boxes(pts, b), iou_level=li, loc_level=ll, level_iou=ious,
                     peak=float(blended[li].max()), mask=masks[li], argmax_xy=pts)


def summarise(scores: Sequence[ViewScore]) -> dict[str, float]:
    """``{"miou": .., "accuracy": .., "n": ..}`` in percent over views (NaN IoUs skipped)."""
    ious = np.array([s.iou for s in scores], dtype=np.float64)
    hits = np.array([s.hit for s in scores], dtype=np.float64)
    miou = float(np.nanmean(ious)) * 100 if np.isfinite(ious).any() else float("nan")
    acc = float(hits.mean()) * 100 if len(hits) else float("nan")
    return {"miou": miou, "accuracy": acc, "n": float(len(scores))}
