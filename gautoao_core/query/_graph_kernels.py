"""Numba kernels behind the query's graph searches (imported lazily by :mod:`.graph`).

They read a symmetric CSR adjacency (``indptr`` (N+1,), ``indices`` (nnz,)) and skip the nodes
outside a boolean mask on the fly, so no restricted copy of the graph is built per query (with
scipy that copy cost more than the search itself at 100k Gaussians). Both find the pieces of the
masked graph with a union-find over its edges (:func:`_pieces`).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _root(parent, x):
    """The root of ``x``'s tree, halving the path to it on the way (each node points to its grandparent)."""
    while parent[x] != x:
        parent[x] = parent[parent[x]]
        x = parent[x]
    return x


@njit(cache=True)
def _pieces(indptr, indices, mask):
    """Union-find forest (int32 (N,) parents) of the graph restricted to ``mask``: every edge between two
    mask nodes joins their trees, the smaller root becoming the parent. The edges are read in storage
    order, which a breadth-first walk does not: its random reads of each node's edge list cost more than
    the tree lookups here (a quarter more time at 100k Gaussians)."""
    n = indptr.shape[0] - 1
    parent = np.arange(n).astype(np.int32)
    for u in range(n):
        if mask[u]:
            for e in range(indptr[u], indptr[u + 1]):
                v = indices[e]
                if v > u and mask[v]:  # the graph is symmetric: each edge once
                    a = _root(parent, u)
                    b = _root(parent, v)
                    if a < b:
                        parent[b] = a
                    elif b < a:
                        parent[a] = b
    return parent


@njit(cache=True)
def masked_bfs(indptr, indices, mask, seed):
    """bool (N,): the nodes reachable from ``seed`` through nodes of ``mask`` (the seed included)."""
    n = indptr.shape[0] - 1
    inside = mask.copy()
    inside[seed] = True  # the walk starts on the seed even outside the mask
    parent = _pieces(indptr, indices, inside)
    r = _root(parent, seed)
    reached = np.zeros(n, np.bool_)
    for s in range(n):
        if inside[s] and _root(parent, s) == r:
            reached[s] = True
    return reached


@njit(cache=True)
def masked_labels(indptr, indices, mask):
    """int64 (N,): connected-component label of every node of ``mask`` (0, 1, ... in order of the
    first node of each piece), -1 outside the mask."""
    n = indptr.shape[0] - 1
    parent = _pieces(indptr, indices, mask)
    lab = np.full(n, -1, np.int64)
    root_label = np.full(n, -1, np.int64)
    k = 0
    for s in range(n):
        if mask[s]:
            r = _root(parent, s)
            if root_label[r] < 0:
                root_label[r] = k
                k += 1
            lab[s] = root_label[r]
    return lab
