"""The query's latency measures give the same answers as the slower code they replace."""

from __future__ import annotations

import numpy as np
import pytest

from gautoao_core.query.pose import _canonical_order


@pytest.mark.parametrize("ties", ["none", "few", "many"])
def test_canonical_order_is_the_lexicographic_order(ties):
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(2000, 3))
    w = rng.random(2000)
    if ties == "few":  # a few runs of equal x, ordered run by run: equal y too, and whole rows repeated
        pts[[7, 900, 1500], 0] = pts[3, 0]
        pts[[900, 1500], 1] = pts[3, 1]
        pts[1999] = pts[5]
        w[1999] = w[5]
        pts[[11, 12], 0] = pts[1998, 0]
    if ties == "many":  # repeated x (and y) values: past _MAX_TIES the full sort takes over
        pts[::5, 0] = pts[0, 0]
        pts[::10, 1] = pts[0, 1]
    assert np.array_equal(_canonical_order(pts, w), np.lexsort((w, pts[:, 2], pts[:, 1], pts[:, 0])))


def test_pose_extents_are_the_two_percentiles():
    from gautoao_core.query.pose import part_pose

    rng = np.random.default_rng(4)
    pts = rng.normal(size=(501, 3)) * [0.05, 0.01, 0.002]
    pose = part_pose(pts, rng.random(501))
    coords = (pts - pose.T_E_O[:3, 3]) @ pose.T_E_O[:3, :3]
    want = np.stack([np.percentile(coords, 2.5, axis=0), np.percentile(coords, 97.5, axis=0)], axis=1)
    np.testing.assert_allclose(pose.bounds, want, rtol=0, atol=1e-12)
    assert pose.bounds.flags.c_contiguous and pose.bounds.shape == (3, 2)


@pytest.fixture(scope="module")
def small_bench_scene():
    from gautoao_core.benchmarks.query import synthetic_api_scene

    return synthetic_api_scene(4000)[0]


def test_confidence_relevancy_features_match_one_query_per_phrase(small_bench_scene):
    """The part and its rivals in one relevancy pass, and the rest of the object by a mask, give
    exactly the per-phrase queries and np.setdiff1d."""
    from gautoao_core.query.confidence import relevancy_features
    from gautoao_core.query.relevancy import CANONICAL_NEGATIVES, relevancy

    scene = small_bench_scene
    sc = scene.context
    for obj, task in [("a knife", "cut bread"), ("a knife", "hand it over")]:
        ans = scene.answer(obj, task)
        res = ans.query
        got = relevancy_features(sc, res, obj, ans.part)
        rivals = [r for r in sc.vocabulary if r != ans.part]
        emb = sc.scene.text(np.asarray(sc.clip.embed_text([obj, ans.part, *rivals, *CANONICAL_NEGATIVES]), np.float32))
        neg = emb[2 + len(rivals):]
        feats = sc.scene.clip[res.level]

        def mean_rel(rows, q, feats=feats, neg=neg):
            return float(relevancy(feats[rows], q, neg).mean())

        r_part = mean_rel(res.part_set, emb[1])
        r_rival = max(mean_rel(res.part_set, q) for q in emb[2:2 + len(rivals)])
        rest = np.setdiff1d(res.object_set, res.part_set)
        r_obj = float(relevancy(sc.scene.clip["whole"][res.object_set], emb[0], neg).mean())
        assert len(rest) > 0 and rivals
        assert got == {"margin": r_part - r_rival, "contrast": r_part - mean_rel(rest, emb[1]), "object": r_obj - 0.5}


def test_dino_view_is_the_render_of_dino_and_relevancy(small_bench_scene):
    """dino_foreground's per-scene DINO rows give the render of the concatenated channels."""
    from gautoao_core.query.virtual_view import dino_foreground, render_channels, view_subset, virtual_view

    sc = small_bench_scene.context
    q = sc.scene
    rng = np.random.default_rng(0)
    keep = np.flatnonzero(q.opacities > 0)
    for _ in range(2):  # the second call reads the cached rows
        obj_rel = rng.random(len(q)).astype(np.float32)
        fg = dino_foreground(sc.splatter, q, obj_rel, keep, 32, max_gaussians=1000)
        sub, grow = view_subset(q, keep, 1000)
        view, K = virtual_view(q.means[keep], 32)
        chans = np.concatenate([q.dino[sub], obj_rel[sub, None]], axis=1)
        img, depth, alpha = render_channels(sc.splatter, q, chans, view, K, 32, 32, keep=sub, chunk=chans.shape[1],
                                            scale_factor=grow)
        assert np.array_equal(fg.alpha, alpha) and np.array_equal(fg.depth, depth)
        assert np.array_equal(fg.relevancy, img[..., -1] / np.maximum(alpha, 1e-6))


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


def test_part_coverage_with_the_scenes_normals_is_the_parts_own(small_bench_scene):
    """part_coverage reads the normals of every Gaussian, computed once: the same as on the part alone."""
    from gautoao_core.query.confidence import gaussian_normals, part_coverage, view_coverage

    sc = small_bench_scene.context
    q = sc.scene
    rng = np.random.default_rng(2)
    part = np.sort(rng.choice(len(q), 300, replace=False))
    quats = rng.normal(size=(len(q), 4)).astype(np.float32)
    scales = rng.uniform(0.001, 0.01, (len(q), 3)).astype(np.float32)
    assert np.array_equal(gaussian_normals(quats, scales)[part], gaussian_normals(quats[part], scales[part]))
    T_E_C = np.tile(np.eye(4), (3, 1, 1))  # the bench's Gaussians face x: one camera looks along +x at the knife
    T_E_C[0, :3, :3] = [[0, 0, 1], [1, 0, 0], [0, 1, 0]]
    T_E_C[:, :3, 3] = [[-0.5, 0, 0.14], [0.5, 0, 0], [0, 0.4, -0.3]]
    want = view_coverage(q.means[part].astype(np.float64), gaussian_normals(q.quats[part], q.scales[part]), T_E_C,
                         sc.K, sc.width, sc.height)
    got = part_coverage(sc, part, T_E_C)
    assert np.array_equal(got.weights, want.weights) and np.array_equal(got.directions, want.directions)
    assert got.weights.max() > 0


def _bench_texts(sc, phrases):
    from gautoao_core.query.relevancy import CANONICAL_NEGATIVES

    emb = sc.scene.text(np.asarray(sc.clip.embed_text([*phrases, *CANONICAL_NEGATIVES]), np.float32))
    return emb[:len(phrases)], emb[len(phrases):]


@pytest.mark.parametrize("level", ["whole", "subpart"])
def test_text_similarities_give_relevancy_bit_for_bit(small_bench_scene, level):
    """A fresh table's first relevancy is relevancy()'s over all rows to the last bit; later ones reuse its
    columns (or add the missing ones) and equal relevancy() on the rows asked for up to float32 rounding."""
    from gautoao_core.query.relevancy import relevancy
    from gautoao_core.query.similarities import TextSimilarities

    sc = small_bench_scene.context
    q = sc.scene
    feats, norms = q.clip[level], q.norms(level)
    (obj, blade, handle, spoon), neg = _bench_texts(sc, ["a knife", "blade", "handle", "spoon"])
    alts = [obj[None], handle[None]]
    table = TextSimilarities(feats, norms)
    got = table.relevancy(blade, neg, alternatives=alts)
    assert np.array_equal(got, relevancy(feats, blade, neg, norms=norms, alternatives=alts))
    assert len(table._where) == 7 and len(table._blocks) == 1  # blade, 4 negatives, 2 alternatives
    rows = np.sort(np.random.default_rng(1).choice(len(q), 900, replace=False))
    pos = np.stack([blade, handle, spoon])  # spoon is new: one more column, for every row
    sub = table.relevancy(pos, neg, rows=rows)
    assert len(table._where) == 8 and sub.shape == (900, 3)
    np.testing.assert_allclose(sub, relevancy(feats[rows], pos, neg), rtol=0, atol=1e-6)
    assert np.array_equal(table.relevancy(blade, neg, alternatives=alts)[rows], got[rows])


def test_stage_two_and_the_confidence_read_the_same_relevancies_as_computed_alone(small_bench_scene):
    """query_gautoao's relevancies are relevancy()'s bit for bit; the confidence features from the
    query's similarities equal those computed from the features (float32 rounding apart)."""
    from gautoao_core.query.answer import other_parts
    from gautoao_core.query.confidence import relevancy_features
    from gautoao_core.query.engine import part_negatives, query_gautoao
    from gautoao_core.query.relevancy import relevancy

    scene = small_bench_scene
    sc, opts = scene.context, scene.config.query.two_stage
    q = sc.scene
    for obj_phrase, part in [("a knife", "blade"), ("the kitchen knife", "handle")]:
        others = other_parts(sc, part)
        (q_obj, q_part, *q_others), neg = _bench_texts(sc, [obj_phrase, part, *others])
        res = query_gautoao(q, sc.splatter, q_obj, q_part, neg, opts, q_others=np.stack(q_others))
        assert set(res.similarities) == {"whole", "subpart"} and len(res.part_set) > 0
        assert np.array_equal(res.object_relevancy, relevancy(q.clip["whole"], q_obj, neg, norms=q.norms("whole")))
        p_neg, p_alt = part_negatives(neg, q_obj, np.stack(q_others), opts)
        assert len(p_alt) == 2
        want = relevancy(q.clip["subpart"], q_part, p_neg, norms=q.norms("subpart"), alternatives=p_alt)
        assert np.array_equal(res.part_relevancy, want)
        from_table = relevancy_features(sc, res, obj_phrase, part)
        res.similarities.clear()
        alone = relevancy_features(sc, res, obj_phrase, part)
        assert from_table.keys() == alone.keys()
        for k in alone:
            assert abs(from_table[k] - alone[k]) < 1e-6, k


def _reference_pose(pts, w):
    """part_pose's frame and bounds by the plain computation: the full lexsort and percentiles along axis 0."""
    from gautoao_core.query.pose import _axes

    order = np.lexsort((w, pts[:, 2], pts[:, 1], pts[:, 0]))
    pts, w = pts[order], w[order]
    c = (w[:, None] * pts).sum(0) / float(w.sum())
    d = pts - c
    cov = (d * w[:, None]).T @ d / float(w.sum())
    evals, evecs = np.linalg.eigh(0.5 * (cov + cov.T))
    R, _ = _axes(evals[::-1].clip(min=0.0), evecs[:, ::-1], c, 0.01, 0.05)
    return c, R, np.percentile(d @ R, [2.5, 97.5], axis=0).T


@pytest.mark.parametrize("ties", [False, True])
def test_part_pose_is_the_plain_computation_bit_for_bit(ties):
    from gautoao_core.query.pose import part_pose

    rng = np.random.default_rng(5)
    pts = (rng.normal(size=(3000, 3)) * [0.05, 0.01, 0.003]).astype(np.float32).astype(np.float64)
    w = rng.random(3000)
    if ties:  # equal x in runs, whole rows repeated
        pts[[10, 20, 30], 0] = pts[0, 0]
        pts[40] = pts[50]
        w[40] = w[50]
    pose = part_pose(pts, w)
    c, R, bounds = _reference_pose(pts, w)
    assert np.array_equal(pose.T_E_O[:3, 3], c) and np.array_equal(pose.T_E_O[:3, :3], R)
    assert np.array_equal(pose.bounds, bounds)
    shuffled = rng.permutation(3000)
    again = part_pose(pts[shuffled], w[shuffled])
    assert np.array_equal(again.T_E_O, pose.T_E_O) and np.array_equal(again.bounds, pose.bounds)
