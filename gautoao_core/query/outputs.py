"""What the 3D query computes, in memory: :class:`QueryResult` (the object and part sets and their
scores) and :class:`DinoForeground` (the DINO foreground of the virtual view, step 2 of the
two-stage query in :mod:`.engine`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class QueryResult:
    """Gaussian index sets and per-Gaussian scores of one query."""

    mode: str
    object_set: np.ndarray        # int indices (all Gaussians in langsplat mode)
    part_set: np.ndarray          # int indices
    part_relevancy: np.ndarray    # (N,) float32, relevancy used to pick the part
    object_relevancy: np.ndarray  # (N,) float32 (zeros in langsplat mode)
    level: str                    # level of the part query
    seed: int = -1
    info: dict[str, Any] = field(default_factory=dict)
    #: (K, D) the negatives ``part_relevancy`` was computed against (the canonical ones, plus in GauTOAO
    #: mode the other parts' phrases or the object phrase, ``engine.part_negatives``); renders of the part map use them too
    part_negatives: np.ndarray | None = None
    #: alternative negative sets of the part query (``relevancy(..., alternatives=)``; GauTOAO mode with both the
    #: object phrase and the other parts as context); empty: ``part_negatives`` alone
    part_alternatives: list[np.ndarray] = field(default_factory=list)
    #: CLIP level -> the answer's :class:`~.similarities.TextSimilarities` on it (GauTOAO mode), which the
    #: confidence features read their relevancies from instead of multiplying the features again
    similarities: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def confidence(self) -> float:
        """The calibrated probability that the part is localised right (query/confidence.py), set by
        ``answer.run_query`` in ``info["confidence"]``; else the mean part relevancy over the part set."""
        if "confidence" in self.info:
            return float(self.info["confidence"]["p"])
        return float(self.part_relevancy[self.part_set].mean()) if len(self.part_set) else 0.0


@dataclass(frozen=True)
class DinoForeground:
    """The DINO foreground of a virtual view (S x S pixels): its camera, renders and PCA-1 mask."""

    view: np.ndarray       # (4, 4) T_V_E, the view's world-to-camera transform
    K: np.ndarray          # (3, 3) its intrinsics (gsplat pixel centres)
    mask: np.ndarray       # (S, S) bool foreground pixels
    relevancy: np.ndarray  # (S, S) rendered object relevancy
    depth: np.ndarray      # (S, S) rendered depth, metres
    dino: np.ndarray       # (S, S, D) rendered DINO features (0 where uncovered)
    alpha: np.ndarray      # (S, S) rendered opacity
    sign: int              # +1 / -1: the side of the first principal component taken as foreground
    coverage: float        # the mask's share of the covered pixels
