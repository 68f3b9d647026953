"""Graph searches over a scene's Gaussians: the kNN graph of their means, the flood fill that grows the
object from its seed, and connected pieces (kernels in :mod:`._graph_kernels`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from .relevancy import l2_normalise


def knn_graph(points: np.ndarray, k: int, radius: float) -> Any:
    """Symmetric sparse adjacency (scipy CSR, N x N): each point's k nearest neighbours within ``radius``."""
    from scipy.sparse import csr_matrix
    from scipy.spatial import cKDTree

    n = len(points)
    k = min(k + 1, n)
    _, idx = cKDTree(points).query(points, k=k, distance_upper_bound=radius, workers=-1)
    idx = idx.reshape(n, -1)
    rows = np.repeat(np.arange(n), idx.shape[1])
    cols = idx.ravel()
    ok = (cols < n) & (cols != rows)
    a = csr_matrix((np.ones(int(ok.sum()), np.int8), (rows[ok], cols[ok])), shape=(n, n))
    return ((a + a.T) > 0).astype(np.int8).tocsr()


def flood_fill(seed: int, graph: Any, dino: np.ndarray, similarity: float,
               allowed: np.ndarray | None = None, reference: np.ndarray | None = None) -> np.ndarray:
    """Breadth-first region growing from ``seed`` over ``graph``, accepting Gaussians whose DINO
    feature has cosine similarity >= ``similarity`` with the seed's (LERF-TOGO's criterion).

    reference: the seed's DINO value; default the seed Gaussian's own feature. The two-stage query
    passes the DINO feature *rendered* at the seed pixel, which averages the Gaussians there and is
    far less noisy than any single lifted Gaussian (edge Gaussians carry mixed features).
    """
    from ._graph_kernels import masked_bfs

    if similarity == -np.inf:  # membership alone decides: no similarity pass over every Gaussian
        ok = np.ones(len(dino), bool)
    else:
        d = l2_normalise(dino)
        ref = d[seed] if reference is None else l2_normalise(np.asarray(reference, np.float64))
        ok = (d @ ref) >= similarity
    if allowed is not None:
        ok &= allowed
    ok[seed] = True
    return np.flatnonzero(masked_bfs(graph.indptr, graph.indices, ok, int(seed)))


def components(graph: Any, nodes_mask: np.ndarray | None = None) -> np.ndarray:
    """Connected-component label of every node of the graph restricted to ``nodes_mask`` (-1 outside it)."""
    from ._graph_kernels import masked_labels

    mask = np.ones(graph.shape[0], bool) if nodes_mask is None else np.asarray(nodes_mask, bool)
    return masked_labels(graph.indptr, graph.indices, mask)


def piece_labels(nodes: np.ndarray, graph: Any) -> np.ndarray:
    """(N,) the connected-piece label of each of ``nodes`` (indices) in the graph restricted to them (-1 elsewhere)."""
    mask = np.zeros(graph.shape[0], bool)
    mask[nodes] = True
    return components(graph, mask)


def largest_component(nodes: np.ndarray, graph: Any, min_fraction: float = 1.0,
                      labels: np.ndarray | None = None) -> np.ndarray:
    """The connected pieces of ``nodes`` in ``graph`` holding at least ``min_fraction`` of the
    largest piece's nodes (1.0: the largest piece only). Sorted indices. labels: ``piece_labels(nodes,
    graph)`` when the caller has them."""
    if len(nodes) == 0:
        return nodes
    lab = piece_labels(nodes, graph) if labels is None else labels
    counts = np.bincount(lab[nodes])
    big = np.flatnonzero(counts >= min_fraction * counts.max())
    return np.sort(nodes[np.isin(lab[nodes], big)])
