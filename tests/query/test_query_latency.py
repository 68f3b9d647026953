"""The query's latency measures give the same answers as the slower code they replace."""

from __future__ import annotations

import numpy as np
import pytest

from gautoao_core.query.pose import _canonical_order


@pytest.mark.parametrize("ties", [False, True])
def test_canonical_order_is_the_lexicographic_order(ties):
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(2000, 3))
    w = rng.random(2000)
    if ties:  # repeated x (and y) values: the fast path must hand over to the full sort
        pts[::5, 0] = pts[0, 0]
        pts[::10, 1] = pts[0, 1]
    assert np.array_equal(_canonical_order(pts, w), np.lexsort((w, pts[:, 2], pts[:, 1], pts[:, 0])))


def test_the_small_virtual_view_gives_the_same_object_and_part():
    """The default view (64 px) against the former 128 px on the benchmark's knife scene."""
    from gautoao_core.benchmarks.query import OBJECTS, TASKS, synthetic_api_scene

    scene, _ = synthetic_api_scene(10_000)
    assert scene.config.query.two_stage.view_size == 64
    pairs = [(OBJECTS[i % len(OBJECTS)], TASKS[i]) for i in (0, 3, 11)]
    small = [scene.answer(o, t) for o, t in pairs]
    scene.config.query.two_stage.view_size = 128
    large = [scene.answer(o, t) for o, t in pairs]
    for a, b in zip(small, large, strict=True):
        assert a.part == b.part and len(a.indices) > 0
        assert np.array_equal(a.object_indices, b.object_indices) and np.array_equal(a.indices, b.indices)
        assert len(a.object_indices) < len(scene)  # the fill separated the knife from the gripper


def test_masked_bfs_reaches_the_seeds_piece_of_the_masked_graph():
    from scipy.sparse.csgraph import connected_components

    from gautoao_core.query._graph_kernels import masked_bfs
    from gautoao_core.query.graph import knn_graph

    rng = np.random.default_rng(5)
    pts = rng.uniform(0, 1, (3000, 3))
    graph = knn_graph(pts, 6, 0.08)
    mask = rng.random(3000) < 0.6
    seed = int(np.flatnonzero(~mask)[0])  # a seed outside the mask still starts the walk
    inside = mask.copy()
    inside[seed] = True
    sub = graph[inside][:, inside]
    _, lab = connected_components(sub, directed=False)
    want = np.flatnonzero(inside)[lab == lab[np.flatnonzero(inside).searchsorted(seed)]]
    got = np.flatnonzero(masked_bfs(graph.indptr, graph.indices, mask, seed))
    assert np.array_equal(got, want) and len(got) > 1


def test_masked_labels_number_the_pieces_of_the_masked_graph_in_order():
    from scipy.sparse.csgraph import connected_components

    from gautoao_core.query._graph_kernels import masked_labels
    from gautoao_core.query.graph import knn_graph

    rng = np.random.default_rng(6)
    graph = knn_graph(rng.uniform(0, 1, (3000, 3)), 6, 0.08)
    mask = rng.random(3000) < 0.5
    lab = masked_labels(graph.indptr, graph.indices, mask)
    assert (lab[~mask] == -1).all()
    _, ref = connected_components(graph[mask][:, mask], directed=False)
    got = lab[mask]
    # the same partition, numbered 0, 1, ... in order of each piece's first node
    assert len(set(zip(got.tolist(), ref.tolist(), strict=True))) == got.max() + 1 == ref.max() + 1 > 5
    first = [int(np.flatnonzero(got == k)[0]) for k in range(got.max() + 1)]
    assert first == sorted(first)
