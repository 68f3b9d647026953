"""One query's text similarities of a scene's feature rows, each text's column computed once.

A two-stage answer asks for the relevancy of several phrases against several negative sets on one
CLIP level: stage 2's part against the canonical negatives and its context in the object, then the
confidence's part and rivals against the canonical negatives alone, on the part and on the rest of
the object (:mod:`.confidence`). Each of those :func:`.relevancy.relevancy` calls multiplies the
level's features by its text matrix again. :class:`TextSimilarities` keeps the cosine similarity of
every row with every text asked so far (one matrix product over all rows per batch of new texts)
and derives each relevancy from the stored columns with the operations :func:`.relevancy.relevancy`
applies to them, so the values are the same to the last bit (tests/query/test_query_latency.py
holds it to that function).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import ShapeError
from .relevancy import TEMPERATURE, _sigmoid, l2_normalise

#: Rows per product, as :func:`.relevancy.relevancy`'s default ``chunk``.
CHUNK = 1 << 16


class TextSimilarities:
    """Cosine similarities of the rows of ``features`` (N, D) float32 with unit text embeddings.

    norms: (N,) float32 the rows' L2 norms (a loaded scene caches them, ``QueryScene.norms``)."""

    def __init__(self, features: np.ndarray, norms: np.ndarray) -> None:
        self.features = features
        self.norms = norms
        self._div = np.maximum(norms, 1e-12)[:, None]
        self._zero = norms <= 0
        self._index: dict[bytes, int] = {}
        self._blocks: list[np.ndarray] = []  # (N, m) column blocks, in the order of ``_index``
        self._where: list[tuple[int, int]] = []  # column -> (block, column in it)

    def _columns(self, texts: Any) -> list[int]:
        """The column of each text row (M, D), computing the new ones in one product."""
        t = np.asarray(texts, np.float32)
        if t.ndim != 2 or t.shape[1] != self.features.shape[1]:
            raise ShapeError(f"text similarities: texts must be (M, D) with D={self.features.shape[1]}, "
                             f"got {tuple(t.shape)}")
        unit = l2_normalise(t)
        keys = [row.tobytes() for row in unit]
        fresh = [k for k in dict.fromkeys(keys) if k not in self._index]
        if fresh:
            if len(fresh) == len(set(keys)):  # all new: the very text matrix relevancy() would multiply by
                texts, cols = unit, {k: j for j, k in reversed(list(enumerate(keys)))}
            else:
                first = {k: j for j, k in reversed(list(enumerate(keys)))}
                texts, cols = unit[[first[k] for k in fresh]], {k: j for j, k in enumerate(fresh)}
            self._blocks.append(self._product(texts))
            for k in fresh:
                self._index[k] = len(self._where)
                self._where.append((len(self._blocks) - 1, cols[k]))
        return [self._index[k] for k in keys]

    def _product(self, unit: np.ndarray) -> np.ndarray:
        """(N, M) similarities with unit texts (M, D): relevancy()'s product and division, in its row
        chunks (BLAS rounds a product differently for other shapes)."""
        out = np.empty((len(self.features), len(unit)), np.float32)
        texts = unit.T
        for start in range(0, len(self.features), CHUNK):
            stop = start + CHUNK
            np.divide(self.features[start:stop] @ texts, self._div[start:stop], out=out[start:stop])
        return out

    def _column(self, c: int, blocks: Any) -> np.ndarray:
        b, j = self._where[c]
        return blocks[b][:, j]

    def _hardest(self, cols: list[int], blocks: Any) -> np.ndarray:
        return np.maximum.reduce([self._column(c, blocks) for c in cols])

    def relevancy(self, positives: Any, negatives: Any, alternatives: Sequence[Any] = (),
                  rows: np.ndarray | None = None, temperature: float = TEMPERATURE) -> np.ndarray:
        """:func:`.relevancy.relevancy` of the rows ``rows`` (indices; None = all) of the features:
        positives (D,) -> (R,), (P, D) -> (R, P); negatives (K, D); alternatives: sets (K_j, D)."""
        q = np.asarray(positives, np.float32)
        single = q.ndim == 1
        q = q[None] if single else q
        n = np.asarray(negatives, np.float32)
        alts = [np.asarray(a, np.float32) for a in alternatives]
        for name, a in (("negatives", n), *(("alternative set", a) for a in alts)):
            if a.ndim != 2 or a.shape[0] < 1:
                raise ShapeError(f"text similarities: {name} must be (K, D) with K >= 1, got {tuple(a.shape)}")
        # one batch, in relevancy()'s order: positives, negatives, alternative sets
        cols = self._columns(np.concatenate([q, n, *alts]))
        pos, neg = cols[:len(q)], cols[len(q):len(q) + len(n)]
        bounds = np.cumsum([len(q) + len(n)] + [len(a) for a in alts]).tolist()
        # the rows asked for, gathered once per block (not once per column)
        blocks: Any = self._blocks if rows is None else {b: self._blocks[b][rows] for b, _ in map(self._where.__getitem__, cols)}
        s_neg = self._hardest(neg, blocks)
        if alts:
            sets = [cols[lo:hi] for lo, hi in zip(bounds[:-1], bounds[1:], strict=True)]
            s_alt = self._hardest(sets[0], blocks)
            for cols in sets[1:]:
                s_alt = np.minimum(s_alt, self._hardest(cols, blocks))
            s_neg = np.maximum(s_neg, s_alt)
        sims = np.stack([self._column(c, blocks) for c in pos], axis=1)
        r = _sigmoid(temperature * (sims - s_neg[:, None]))
        r[self._zero if rows is None else self._zero[rows]] = 0.0
        return r[:, 0] if single else r
