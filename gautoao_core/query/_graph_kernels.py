"""Numba kernels behind the query's graph searches (imported lazily by :mod:`.engine`).

They walk a symmetric CSR adjacency (``indptr`` (N+1,), ``indices`` (nnz,)) and skip the nodes
outside a boolean mask on the fly, so no restricted copy of the graph is built per query (with
scipy that copy cost more than the search itself at 100k Gaussians).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _grow(indptr, indices, mask, lab, queue, seed, k):
    """Breadth-first from ``seed``: give label ``k`` to every unlabelled node of ``mask`` it reaches."""
    lab[seed] = k
    queue[0] = seed
    head, tail = 0, 1
    while head < tail:
        u = queue[head]
        head += 1
        for e in range(indptr[u], indptr[u + 1]):
            v = indices[e]
            if mask[v] and lab[v] < 0:
                lab[v] = k
                queue[tail] = v
                tail += 1


@njit(cache=True)
def masked_bfs(indptr, indices, mask, seed):
    """bool (N,): the nodes reachable from ``seed`` through nodes of ``mask`` (the seed included)."""
    n = indptr.shape[0] - 1
    lab = np.full(n, -1, np.int64)
    _grow(indptr, indices, mask, lab, np.empty(n, np.int64), seed, 0)
    return lab == 0


@njit(cache=True)
def masked_labels(indptr, indices, mask):
    """int64 (N,): connected-component label of every node of ``mask`` (0, 1, ... in order of the
    first node of each piece), -1 outside the mask."""
    n = indptr.shape[0] - 1
    lab = np.full(n, -1, np.int64)
    queue = np.empty(n, np.int64)
    k = 0
    for s in range(n):
        if mask[s] and lab[s] < 0:
            _grow(indptr, indices, mask, lab, queue, s, k)
            k += 1
    return lab
