"""The minimum-support rule for a part's pieces, stated in pixels of the capture views.

The part's candidate Gaussians fall into connected pieces (:func:`.graph.components`). A piece is
evidence of the part when the capture shows it: it is what at least ``min_px`` pixels of at least
``min_views`` of the fitted views see. A pixel belongs to a piece when the piece's rendered share of
it exceeds one half, rendered with the whole model, so that what lies in front of the piece (the
gripper, the object's other side) hides it. The rule is absolute, in the views' own pixels at the
capture's resolution: a needle a pixel wide and thirty long passes it, a speck that covers a pixel or
two, a clump the gripper hides, or a piece one view alone sees does not. The two-stage query applies it
to the pieces its fraction rule keeps (:func:`.engine.part_pieces`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ShapeError
from ..types import check_shape
from .virtual_view import render_channels

#: Pieces measured per query (the largest ones); smaller ones beyond them are dropped unmeasured.
MAX_PIECES = 64


@dataclass(frozen=True)
class SupportViews:
    """The views a piece's support is counted in: view matrices T_C_E (V, 4, 4), the rasteriser's K
    (3, 3) at (width, height) px, the capture's own resolution."""

    view_mats: np.ndarray
    K: np.ndarray
    width: int
    height: int

    def __post_init__(self) -> None:
        check_shape("support views", self.view_mats, (None, 4, 4))
        check_shape("support K", self.K, (3, 3))
        if self.width < 1 or self.height < 1:
            raise ShapeError(f"support views: width and height must be positive, got {self.width}x{self.height}")


def support_views(T_E_C: np.ndarray, fit_views: list[int] | None, K_raster: np.ndarray, width: int, height: int,
                  max_views: int) -> SupportViews:
    """At most ``max_views`` of the fitted views (``fit_views`` indices into T_E_C (V, 4, 4); None: all),
    evenly spread over the capture; K_raster: the rasteriser's K at (width, height)."""
    idx = np.arange(len(T_E_C)) if fit_views is None else np.asarray(fit_views, int)
    if max_views > 0 and len(idx) > max_views:
        idx = idx[np.unique(np.linspace(0, len(idx) - 1, max_views).round().astype(int))]
    return SupportViews(np.linalg.inv(np.asarray(T_E_C, np.float64)[idx]), np.asarray(K_raster, np.float64),
                        int(width), int(height))


def piece_pixels(splatter: Any, scene: Any, labels: np.ndarray, n_pieces: int, keep: np.ndarray,
                 views: SupportViews) -> np.ndarray:
    """(n_pieces, V) int: the pixels of each view that each piece owns (its rendered share > 0.5).

    labels: (N,) piece index per Gaussian (-1 for none); keep: the Gaussians rendered (indices), the
    occluders included."""
    from .evaluate import footprint_box  # lazily: evaluate imports the query modules

    onehot = np.zeros((len(keep), n_pieces), np.float32)
    lab = labels[keep]
    inside = lab >= 0
    onehot[np.flatnonzero(inside), lab[inside]] = 1.0
    pieces = np.flatnonzero(labels >= 0)
    out = np.zeros((n_pieces, len(views.view_mats)), np.int64)
    for v, view in enumerate(views.view_mats):
        # only the pixels the pieces can reach are rendered (every Gaussian still occludes there)
        x0, y0, x1, y1 = footprint_box(scene, view, views.K, views.width, views.height, pieces)
        if x1 <= x0 or y1 <= y0:
            continue
        K = views.K.copy()
        K[0, 2] -= x0
        K[1, 2] -= y0
        img, _, _ = render_channels(splatter, scene, onehot, view, K, x1 - x0, y1 - y0, keep=keep)
        out[:, v] = (img > 0.5).sum(axis=(0, 1))
    return out


def supported(pixels: np.ndarray, min_px: int, min_views: int) -> np.ndarray:
    """(P,) bool: pieces owning at least ``min_px`` pixels in at least ``min_views`` views; pixels (P, V)."""
    return ((pixels >= min_px).sum(axis=1) >= min(min_views, pixels.shape[1])) if pixels.size else np.zeros(0, bool)


def supported_part(cand: np.ndarray, graph: Any, splatter: Any, scene: Any, keep: np.ndarray, views: SupportViews,
                   min_px: int, min_views: int, labels: np.ndarray | None = None) -> tuple[np.ndarray, dict[str, Any]]:
    """(part, info): the candidates (indices) in the pieces the views support (:func:`supported`);
    when none is, the piece owning the most pixels over all views (a query always returns a part).
    One piece is kept as it is, without rendering. labels: the pieces' labels
    (:func:`.graph.piece_labels`) of ``cand`` or of a set ``cand`` is a union of whole pieces of."""
    from .graph import piece_labels

    lab = piece_labels(cand, graph) if labels is None else labels
    sizes = np.bincount(lab[cand])
    if len(np.flatnonzero(sizes)) <= 1:
        return np.sort(cand), {"pieces": 1, "kept": 1}
    order = np.argsort(-sizes)[: min(MAX_PIECES, int((sizes > 0).sum()))]
    remap = np.full(len(sizes), -1)
    remap[order] = np.arange(len(order))
    labels = np.full(graph.shape[0], -1)
    labels[cand] = remap[lab[cand]]
    px = piece_pixels(splatter, scene, labels, len(order), keep, views)
    ok = supported(px, min_px, min_views)
    if not ok.any():
        ok[int(np.argmax(px.sum(axis=1)))] = True
    part = np.sort(cand[np.isin(labels[cand], np.flatnonzero(ok))])
    return part, {"pieces": int((sizes > 0).sum()), "kept": int(ok.sum()), "views": int(px.shape[1]),
                  "kept_px_median": [int(np.median(p)) for p in px[ok]]}
