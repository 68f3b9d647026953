"""Two-stage query vs the LangSplat baseline on a hand-built scene with known answers.

Scene (in E): a gripper block at the origin and a rod (the object) along +z with two parts,
'tip' (upper half) and 'shaft' (lower half). CLIP features are built from concept vectors so the
expected relevancy is known; the coarse level lights up only the rod's lower part (the LangSplat
failure the two-stage query exists for), DINO separates rod from gripper.
"""

import numpy as np
import pytest

from gautoao_core.errors import GautoaoError
from gautoao_core.query.engine import (
    QueryScene,
    TwoStageOptions,
    part_negatives,
    query_gautoao,
    query_langsplat,
    snap_seed,
)
from gautoao_core.query.graph import flood_fill, knn_graph, largest_component
from gautoao_core.query.virtual_view import virtual_view
from gautoao_core.registry import load_registry

D = 16


def _concepts():
    rng = np.random.default_rng(3)
    v = rng.normal(size=(8, D))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    names = ["rod", "tip", "shaft", "gripper", "object", "things", "stuff", "texture"]
    return dict(zip(names, v, strict=True))


def _scene(seed=0):
    rng = np.random.default_rng(seed)
    c = _concepts()
    rod = np.stack([rng.normal(0, 0.004, 400), rng.normal(0, 0.004, 400), rng.uniform(0.03, 0.15, 400)], 1)
    grip = np.stack([rng.uniform(-0.03, 0.03, 200), rng.uniform(-0.01, 0.01, 200), rng.uniform(-0.02, 0.02, 200)], 1)
    means = np.concatenate([rod, grip]).astype(np.float32)
    n = len(means)
    is_rod = np.arange(n) < 400
    is_tip = is_rod & (means[:, 2] > 0.09)
    noise = lambda: rng.normal(0, 0.05, (n, D))  # noqa: E731
    whole = np.where(is_rod[:, None], c["rod"], c["gripper"]) + noise()
    whole[is_tip] = c["things"] + rng.normal(0, 0.05, (is_tip.sum(), D))  # coarse level misses half the rod
    sub = np.where(is_tip[:, None], c["tip"], np.where(is_rod[:, None], c["shaft"], c["gripper"])) + noise()
    part = whole.copy()
    dino = np.zeros((n, 4))
    dino[is_rod, 0] = 1
    dino[~is_rod, 1] = 1
    dino += rng.normal(0, 0.05, dino.shape)
    quats = np.tile([1.0, 0, 0, 0], (n, 1))
    scene = QueryScene(means, quats.astype(np.float32), np.full((n, 3), 0.004, np.float32), np.full(n, 0.9, np.float32),
                       np.full((n, 3), 0.5, np.float32),
                       {"whole": whole.astype(np.float32), "part": part.astype(np.float32), "subpart": sub.astype(np.float32)},
                       dino.astype(np.float32))
    return scene, is_rod, is_tip, c


@pytest.fixture(scope="module")
def splatter():
    return load_registry().create("splatter", "cpu")


def _iou(a_idx, b_mask):
    a = np.zeros(len(b_mask), bool)
    a[a_idx] = True
    return (a & b_mask).sum() / max((a | b_mask).sum(), 1)


def test_two_stage_recovers_object_and_part(splatter):
    scene, is_rod, is_tip, c = _scene()
    neg = np.stack([c[k] for k in ("object", "things", "stuff", "texture")])
    # here rod and gripper have orthogonal DINO features: a threshold between 0 and 1 separates them
    res = query_gautoao(scene, splatter, c["rod"], c["tip"], neg, TwoStageOptions(fill_similarity=0.5))
    assert _iou(res.object_set, is_rod) > 0.95  # the flood fill recovers the whole rod, not the gripper
    assert _iou(res.part_set, is_tip) > 0.85
    assert res.seed in np.flatnonzero(is_rod)
    assert 0 < res.confidence <= 1


def test_permissive_default_keeps_the_part(splatter):
    scene, is_rod, is_tip, c = _scene()
    neg = np.stack([c[k] for k in ("object", "things", "stuff", "texture")])
    res = query_gautoao(scene, splatter, c["rod"], c["tip"], neg, TwoStageOptions())
    assert is_rod[res.object_set].sum() >= 0.95 * is_rod.sum()  # nothing of the object is cut away
    assert _iou(res.part_set, is_tip) > 0.85  # the finest level still finds the part alone


def test_langsplat_baseline_picks_a_level_without_grouping(splatter):
    scene, is_rod, is_tip, c = _scene()
    neg = np.stack([c[k] for k in ("object", "things", "stuff", "texture")])
    res = query_langsplat(scene, c["tip"], neg, TwoStageOptions())
    assert res.level == "subpart" and len(res.object_set) == len(scene)
    assert _iou(res.part_set, is_tip) > 0.8


def test_flood_fill_stops_at_dino_boundary():
    pts = np.array([[0, 0, 0], [0.01, 0, 0], [0.02, 0, 0], [0.03, 0, 0]], float)
    dino = np.array([[1, 0], [1, 0.1], [0, 1], [1, 0]], float)
    g = knn_graph(pts, 2, 0.015)
    assert flood_fill(0, g, dino, 0.9).tolist() == [0, 1]  # node 2 differs; node 3 is only reachable through it
    assert largest_component(np.array([0, 1, 3]), g).tolist() == [0, 1]


def test_virtual_view_sees_the_cloud():
    scene, *_ = _scene()
    view, K = virtual_view(scene.means, 64)
    pc = scene.means @ view[:3, :3].T + view[:3, 3]
    assert (pc[:, 2] > 0).all()
    uv = pc[:, :2] / pc[:, 2:] * K[0, 0] + K[0, 2]
    assert (uv > 0).all() and (uv < 64).all()


def _knife_scene(seed=0):
    """A knife held by its handle end: blade and handle differ in DINO more than handle and gripper do."""
    rng = np.random.default_rng(seed)
    c = _concepts()  # 'rod' plays the knife, 'tip' the blade, 'shaft' the handle
    blade = np.stack([rng.normal(0, 0.004, 300), rng.normal(0, 0.004, 300), rng.uniform(0.10, 0.18, 300)], 1)
    handle = np.stack([rng.normal(0, 0.004, 250), rng.normal(0, 0.004, 250), rng.uniform(0.025, 0.10, 250)], 1)
    grip = np.stack([rng.uniform(-0.03, 0.03, 300), rng.uniform(-0.01, 0.01, 300), rng.uniform(-0.02, 0.03, 300)], 1)
    means = np.concatenate([blade, handle, grip]).astype(np.float32)
    n = len(means)
    label = np.repeat([0, 1, 2], [300, 250, 300])  # blade, handle, gripper
    e = np.eye(4)
    protos = np.stack([e[0], e[0] * 0.2 + e[1], (e[0] + e[1]) * 0.25 + e[2]])
    protos /= np.linalg.norm(protos, axis=1, keepdims=True)
    dino = protos[label] + rng.normal(0, 0.05, (n, 4))
    whole = np.where((label < 2)[:, None], c["rod"], c["gripper"]) + rng.normal(0, 0.05, (n, D))
    sub = np.stack([c["tip"], c["shaft"], c["gripper"]])[label] + rng.normal(0, 0.05, (n, D))
    scene = QueryScene(means, np.tile(np.float32([1, 0, 0, 0]), (n, 1)), np.full((n, 3), 0.004, np.float32),
                       np.full(n, 0.9, np.float32), np.full((n, 3), 0.5, np.float32),
                       {"whole": whole.astype(np.float32), "part": whole.astype(np.float32), "subpart": sub.astype(np.float32)},
                       dino.astype(np.float32))
    return scene, label, protos, c


def test_contrast_fill_keeps_parts_unlike_the_seed_and_drops_the_gripper(splatter):
    scene, label, protos, c = _knife_scene()
    # the construction: seen from either part, the gripper looks more like it than the other part does,
    # so no threshold on similarity to one seed keeps both parts and drops the gripper
    assert protos[0] @ protos[1] < protos[0] @ protos[2] and protos[1] @ protos[0] < protos[1] @ protos[2]
    neg = np.stack([c[k] for k in ("object", "things", "stuff", "texture")])
    res = query_gautoao(scene, splatter, c["rod"], c["shaft"], neg, TwoStageOptions())
    in_obj = np.isin(np.arange(len(label)), res.object_set)
    assert in_obj[label == 0].mean() > 0.95 and in_obj[label == 1].mean() > 0.95
    assert in_obj[label == 2].mean() < 0.05
    assert res.info["contrast"]["dino"]["used"] and res.info["contrast"]["dino"]["prototype_cosine"] < 0.9
    assert _iou(res.part_set, label == 1) > 0.85
    # the seed criterion either cuts a part or keeps the gripper
    for sim in (-1.0, 0.0, 0.2, 0.3, 0.5, 0.9):
        seeded = query_gautoao(scene, splatter, c["rod"], c["shaft"], neg,
                               TwoStageOptions(fill_reference="seed", fill_similarity=sim))
        kept = np.isin(np.arange(len(label)), seeded.object_set)
        assert min(kept[label == 0].mean(), kept[label == 1].mean()) < 0.5 or kept[label == 2].mean() > 0.5


def test_contrast_fill_without_anything_to_contrast_keeps_the_connected_object(splatter):
    scene, label, protos, c = _knife_scene()
    obj = label < 2
    sub = QueryScene(scene.means[obj], scene.quats[obj], scene.scales[obj], scene.opacities[obj], scene.rgb[obj],
                     {k: v[obj] for k, v in scene.clip.items()}, scene.dino[obj])
    neg = np.stack([c[k] for k in ("object", "things", "stuff", "texture")])
    res = query_gautoao(sub, splatter, c["rod"], c["shaft"], neg, TwoStageOptions())
    # relevancy is flat over a lone object: no clearly-other Gaussians, so nothing is cut away
    assert not res.info["contrast"]["dino"]["used"]
    assert len(res.object_set) >= 0.98 * obj.sum()


def test_contrast_on_the_finest_clip_level_keeps_the_part_whose_dino_blurs_into_the_gripper(splatter):
    """Where the handle touches the gripper, its DINO features (coarse patches) are the gripper's; its
    finest-level CLIP features (from the part's own masks) are still the handle's."""
    scene, label, protos, c = _knife_scene()
    contact = (label == 1) & (scene.means[:, 2] < 0.05)
    rng = np.random.default_rng(7)
    scene.dino[contact] = protos[2] + rng.normal(0, 0.05, (contact.sum(), 4))
    neg = np.stack([c[k] for k in ("object", "things", "stuff", "texture")])
    dino_only = query_gautoao(scene, splatter, c["rod"], c["shaft"], neg, TwoStageOptions(contrast_features=["dino"]))
    both = query_gautoao(scene, splatter, c["rod"], c["shaft"], neg, TwoStageOptions(contrast_features=["dino", "subpart"]))
    member = lambda res: np.isin(np.arange(len(label)), res.object_set)  # noqa: E731
    assert member(dino_only)[contact].mean() < 0.05
    assert member(both)[contact].mean() > 0.95
    assert member(both)[label == 2].mean() < 0.05  # the gripper still stays out
    assert set(both.info["contrast"]) == {"dino", "subpart"}
    assert _iou(both.part_set, label == 1) > _iou(dino_only.part_set, label == 1) + 0.2


def test_contrast_features_must_name_dino_or_a_clip_level_the_scene_has(splatter):
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match="contrast_features"):
        TwoStageOptions(contrast_features=["colour"])
    scene, label, protos, c = _knife_scene()
    del scene.clip["part"]
    neg = np.stack([c[k] for k in ("object", "things", "stuff", "texture")])
    with pytest.raises(GautoaoError, match="contrast_features: 'part' is neither 'dino' nor one of the scene's CLIP levels"):
        query_gautoao(scene, splatter, c["rod"], c["shaft"], neg, TwoStageOptions(contrast_features=["dino", "part"]))


def test_a_seed_outside_the_fill_criterion_moves_to_the_nearest_member():
    means = np.array([[0, 0, 0], [0.01, 0, 0], [0.05, 0, 0], [0.002, 0.001, 0]], float)
    assert snap_seed(1, means, np.array([1, 2])) == 1  # already a member
    assert snap_seed(0, means, np.array([1, 2, 3])) == 3  # nearest member
    assert snap_seed(0, means, np.array([], int)) == 0  # nothing to move to


def _finest_level_scene(seed, tip, shaft):
    """The rod scene with its finest-level features replaced: tip(c) on the tip, shaft(c) on the shaft
    (c: the concept vectors), plus noise; and the canonical negatives."""
    scene, is_rod, is_tip, c = _scene()
    rng = np.random.default_rng(seed)
    sub = scene.clip["subpart"].copy()
    on_shaft = is_rod & ~is_tip
    sub[is_tip] = tip(c) + rng.normal(0, 0.05, (is_tip.sum(), D))
    sub[on_shaft] = shaft(c) + rng.normal(0, 0.05, (on_shaft.sum(), D))
    scene.clip["subpart"] = sub.astype(np.float32)
    return scene, is_rod, is_tip, c, np.stack([c[k] for k in ("object", "things", "stuff", "texture")])


def test_the_object_phrase_as_a_negative_separates_the_part_from_the_rest_of_the_object(splatter):
    """At the finest level every piece of an object also looks like the object (its crop shows it), so
    against the canonical negatives alone the whole rod is relevant to 'tip'; the rod itself as one
    more negative leaves only the piece that is more tip than rod."""
    scene, is_rod, is_tip, c, neg = _finest_level_scene(5, lambda c: c["tip"] + 0.9 * c["rod"],
                                                        lambda c: c["rod"] + 0.5 * c["tip"])
    plain = query_gautoao(scene, splatter, c["rod"], c["tip"], neg, TwoStageOptions(object_as_negative=False))
    res = query_gautoao(scene, splatter, c["rod"], c["tip"], neg, TwoStageOptions())
    assert _iou(plain.object_set, is_rod) > 0.95 and _iou(res.object_set, is_rod) > 0.95  # stage 1 is the same
    assert _iou(plain.part_set, is_tip) < 0.7
    assert _iou(res.part_set, is_tip) > 0.85
    assert len(res.part_negatives) == len(neg) + 1 and np.allclose(res.part_negatives[-1], c["rod"])
    assert len(plain.part_negatives) == len(neg)


def test_the_other_parts_as_negatives_keep_a_part_that_is_most_of_the_object(splatter):
    """A part that is most of the object (a held padlock's body) mostly looks like the object itself: its
    crops cover most of the object. Against the object phrase it loses everywhere and the part found is
    noise; against the object's other part it wins, and the other part's Gaussians lose; against either
    context (both options on) it wins too."""
    scene, is_rod, is_tip, c, neg = _finest_level_scene(7, lambda c: c["tip"] + 0.3 * c["rod"],
                                                        lambda c: c["rod"] + 0.6 * c["shaft"])
    shaft = is_rod & ~is_tip
    object_only = TwoStageOptions(other_parts_as_negatives=False)
    as_object = query_gautoao(scene, splatter, c["rod"], c["shaft"], neg, object_only)
    alone = TwoStageOptions(other_parts_as_negatives=True, object_as_negative=False)
    res = query_gautoao(scene, splatter, c["rod"], c["shaft"], neg, alone, q_others=c["tip"][None])
    either = query_gautoao(scene, splatter, c["rod"], c["shaft"], neg, TwoStageOptions(other_parts_as_negatives=True),
                           q_others=c["tip"][None])
    assert _iou(res.object_set, is_rod) > 0.95 and _iou(as_object.object_set, is_rod) > 0.95  # stage 1 is the same
    assert _iou(as_object.part_set, shaft) < 0.6
    assert _iou(res.part_set, shaft) > 0.85 and _iou(either.part_set, shaft) > 0.85
    assert len(res.part_negatives) == len(neg) + 1 and np.allclose(res.part_negatives[-1], c["tip"])
    assert len(either.part_negatives) == len(neg) and len(either.part_alternatives) == 2
    off = query_gautoao(scene, splatter, c["rod"], c["shaft"], neg, object_only, q_others=c["tip"][None])
    assert np.allclose(off.part_negatives[-1], c["rod"])  # off: the object phrase, as without other parts
    assert off.part_alternatives == []


def test_either_context_keeps_a_part_that_looks_like_its_sibling(splatter):
    """A small part of the same material as its sibling (a screwdriver's tip beside its steel shaft) looks
    more like the sibling than like itself, so against the other parts it loses; against the object phrase
    it wins. The shaft loses to both contexts, so with either context the tip is found and nothing more."""
    scene, is_rod, is_tip, c, neg = _finest_level_scene(11, lambda c: 0.8 * c["tip"] + c["shaft"] + 0.5 * c["rod"],
                                                        lambda c: c["rod"] + c["shaft"] + 0.3 * c["tip"])
    others = c["shaft"][None]
    alone = query_gautoao(scene, splatter, c["rod"], c["tip"], neg,
                          TwoStageOptions(other_parts_as_negatives=True, object_as_negative=False), q_others=others)
    either = query_gautoao(scene, splatter, c["rod"], c["tip"], neg, TwoStageOptions(other_parts_as_negatives=True),
                           q_others=others)
    assert _iou(alone.part_set, is_tip) < 0.6
    assert _iou(either.part_set, is_tip) > 0.85


def test_part_negatives_fall_back_to_the_object_phrase():
    neg, obj, others = np.eye(4)[:2], np.eye(4)[2], np.eye(4)[3:]
    alone = TwoStageOptions(other_parts_as_negatives=True, object_as_negative=False)
    both = TwoStageOptions(other_parts_as_negatives=True)
    n, alt = part_negatives(neg, obj, others, both)  # either context: two alternative sets
    assert np.allclose(n, neg) and len(alt) == 2 and np.allclose(alt[0], obj[None]) and np.allclose(alt[1], others)
    for opts, want in ((alone, [0, 1, 3]), (TwoStageOptions(other_parts_as_negatives=False), [0, 1, 2])):  # one context joins the negatives
        n, alt = part_negatives(neg, obj, others, opts)
        assert np.allclose(n, np.eye(4)[want]) and alt == []
    for missing in (None, np.zeros((0, 4))):  # no other parts known: the object phrase
        n, alt = part_negatives(neg, obj, missing, both)
        assert np.allclose(n, np.eye(4)[:3]) and alt == []
    n, alt = part_negatives(neg, obj, None, TwoStageOptions(object_as_negative=False))
    assert np.allclose(n, neg) and alt == []
