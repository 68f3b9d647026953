"""Lifted CLIP features in the low-dimensional subspace they span, for fast repeated queries.

A learning-free lifted feature is a blend of the 2D features of the masks a Gaussian was seen in,
so the (N, 512) features of a scene span far fewer dimensions than 512 (the simulated scenes: 99.99%
of their energy in under 50). Every query reads each level's features once or twice; at 100k
Gaussians a 512-d float32 level is 205 MB, and those reads dominated a query.

:func:`compress_clip` finds one orthonormal basis B (D, k) for all levels from the uncentred second
moment of their unit rows (a fixed random sample of rows), keeps the smallest k that holds all but
``tolerance`` of the energy, and replaces each level's features F by ``F @ B`` plus a zero column.
:meth:`FeatureBasis.text` maps a unit text embedding t to ``[B^T t, sqrt(1 - |B^T t|^2)]``: still
unit, and its dot product with a compressed feature equals ``F . t`` restricted to the subspace,
so relevancy (which normalises both sides) is that of the projected feature against the original
text. The part of a feature outside the subspace (at most ``tolerance`` of the energy) is dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .engine import QueryScene


@dataclass(frozen=True)
class FeatureBasis:
    """basis: (D, k) orthonormal columns; the scene's CLIP features are (N, k + 1) in it."""

    basis: np.ndarray
    retained: float  # fraction of the sampled features' energy inside the subspace

    @property
    def dim(self) -> int:
        return int(self.basis.shape[1]) + 1

    def text(self, embeddings: np.ndarray) -> np.ndarray:
        """(M, D) text embeddings -> (M, k + 1) unit vectors in the compressed space."""
        t = np.asarray(embeddings, np.float64)
        t = t / np.maximum(np.linalg.norm(t, axis=-1, keepdims=True), 1e-12)
        c = t @ self.basis
        rest = np.sqrt(np.clip(1.0 - (c * c).sum(-1, keepdims=True), 0.0, None))
        return np.concatenate([c, rest], axis=-1).astype(np.float32)


def compress_clip(scene: QueryScene, tolerance: float = 1e-5, sample: int = 20_000, seed: int = 0
                  ) -> FeatureBasis | None:
    """Replace ``scene.clip`` by its coordinates in the features' own subspace (module docstring).

    Returns the basis, or None (features left as they are) when ``tolerance`` is 0 or the subspace
    would keep more than half of the dimensions (there is little to gain)."""
    if tolerance <= 0 or not scene.clip:
        return None
    rng = np.random.default_rng(seed)
    rows = []
    for x in scene.clip.values():
        pick = rng.choice(len(x), min(sample, len(x)), replace=False)
        r = np.asarray(x[pick], np.float64)
        rows.append(r / np.maximum(np.linalg.norm(r, axis=1, keepdims=True), 1e-12))
    s = np.concatenate(rows)
    evals, evecs = np.linalg.eigh(s.T @ s)
    evals, evecs = evals[::-1].clip(min=0.0), evecs[:, ::-1]
    total = float(evals.sum())
    if total <= 0:
        return None
    kept = np.cumsum(evals) / total
    k = int(np.searchsorted(kept, 1.0 - tolerance)) + 1
    d = s.shape[1]
    if k > d // 2:
        return None
    basis = np.ascontiguousarray(evecs[:, :k], dtype=np.float32)
    for lv, x in list(scene.clip.items()):
        c = np.zeros((len(x), k + 1), np.float32)
        c[:, :k] = np.asarray(x, np.float32) @ basis
        scene.clip[lv] = c
    scene.cache.clear()  # row norms were of the full features
    scene.clip_basis = FeatureBasis(basis=basis, retained=float(kept[k - 1]))
    return scene.clip_basis
