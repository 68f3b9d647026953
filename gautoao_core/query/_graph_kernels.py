"""Numba kernels behind the query's graph searches (imported lazily by :mod:`.graph`).

They walk a symmetric CSR adjacency (``indptr`` (N+1,), ``indices`` (nnz,)) and skip the nodes
outside a boolean mask on the fly, so no restricted copy of the graph is built per query (with
scipy that copy cost more than the search itself at 100k Gaussians).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _walk(indptr, indices, todo, queue, seed):
    """Breadth-first from ``seed`` through the nodes still in ``todo``, taking each out of it as it
    is reached; returns how many nodes it reached (they are ``queue[:count]``). One bool array read
    per edge (not a mask and a seen flag: a fifth less time at 100k Gaussians), and an int32
    queue, keep more of the walk's random reads in the cache."""
    todo[seed] = False
    queue[0] = seed
    head, tail = 0, 1
    while head < tail:
        u = queue[head]
        head += 1
        for e in range(indptr[u], indptr[u + 1]):
            v = indices[e]
            if todo[v]:
                todo[v] = False
                queue[tail] = v
                tail += 1
    return tail


@njit(cache=True)
def masked_bfs(indptr, indices, mask, seed):
    """bool (N,): the nodes reachable from ``seed`` through nodes of ``mask`` (the seed included)."""
    n = indptr.shape[0] - 1
    todo = mask.copy()
    _walk(indptr, indices, todo, np.empty(n, np.int32), seed)
    reached = mask & ~todo
    reached[seed] = True
    return reached


@njit(cache=True)
def masked_labels(indptr, indices, mask):
    """int64 (N,): connected-component label of every node of ``mask`` (0, 1, ... in order of the
    first node of each piece), -1 outside the mask."""
    n = indptr.shape[0] - 1
    lab = np.full(n, -1, np.int64)
    todo = mask.copy()
    queue = np.empty(n, np.int32)
    k = 0
    for s in range(n):
        if todo[s]:
            for i in range(_walk(indptr, indices, todo, queue, s)):
                lab[queue[i]] = k
            k += 1
    return lab
