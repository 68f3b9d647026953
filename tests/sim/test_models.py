"""The simulated foundation models: contracts, ideal behaviour at strength 0, realistic errors at 1."""

from __future__ import annotations

import numpy as np
import pytest
from sim_helpers import make_devices

from gautoao_core.errors import GautoaoError
from gautoao_core.testing import check_feature_extractor, check_segmenter
from gautoao_core.truth import GroundTruth
from gautoao_core.types import ImageInput


@pytest.fixture(scope="module")
def views():
    """Eight labelled views of the bouquet at 320x240 with their label names."""
    import gautoao_plugins.sim as sim

    from gautoao_core.registry import Registry

    reg = Registry()
    reg.register_plugin(sim)
    cam, arm = make_devices(reg, camera={"width": 320, "height": 240, "world": "models"}, arm={"world": "models"})
    out = []
    with cam, arm:
        info = cam.ground_truth()
        names = {0: "background", 1: "gripper", **info.parts}
        q0 = arm.state().joints.copy()
        for k in range(8):
            q = q0.copy()
            q[5] += np.radians(-150 + 40 * k)
            q[4] += np.radians(25 * (k % 2))
            arm.move_joints(q)
            f = cam.read()
            out.append(ImageInput(f.rgb, GroundTruth(f.labels, k, names, info.description)))
    return out


def _create(kind, name, **opts):
    import gautoao_plugins.sim as sim

    from gautoao_core.registry import Registry

    reg = Registry()
    reg.register_plugin(sim)
    return reg.create(kind, name, opts)


def test_contracts_and_identity_changes_with_options(views):
    check_segmenter(_create("segmenter", "sim-sam"), views[0])
    check_feature_extractor(_create("feature_extractor", "sim-clip"), views[0])
    check_feature_extractor(_create("feature_extractor", "sim-dino"), views[0])
    for kind, name, opt in (("segmenter", "sim-sam", {"miss_prob": 0.2}), ("feature_extractor", "sim-clip", {"strength": 0.5}),
                            ("feature_extractor", "sim-dino", {"stride": 8})):
        assert _create(kind, name).identity() != _create(kind, name, **opt).identity()
        assert _create(kind, name).identity() == _create(kind, name).identity()


def test_models_refuse_images_without_labels(views):
    img = ImageInput(views[0].rgb)
    with pytest.raises(GautoaoError, match="ground-truth labels"):
        _create("segmenter", "sim-sam").segment(img)
    with pytest.raises(GautoaoError, match="ground-truth labels"):
        _create("feature_extractor", "sim-dino").dense(img)


def test_sim_sam_ideal_levels_follow_the_labels_and_corruptions_change_them(views):
    img = views[1]
    ideal = _create("segmenter", "sim-sam", strength=0.0).segment(img)
    obj = img.truth.labels >= 10
    whole = ideal.levels["whole"].masks
    assert any(np.array_equal(m, obj) for m in whole)                              # the object
    assert any(np.array_equal(m, obj | (img.truth.labels == 1)) for m in whole)          # object + gripper
    for m in ideal.levels["part"].masks:                                           # parts are label-pure
        assert len(np.unique(img.truth.labels[m])) == 1
    parts_on_obj = [m for m in ideal.levels["part"].masks if (img.truth.labels[m] >= 10).all()]
    subs_on_obj = [m for m in ideal.levels["subpart"].masks if (img.truth.labels[m] >= 10).all()]
    assert len(subs_on_obj) > len(parts_on_obj) >= 3
    assert np.all(ideal.levels["part"].scores > 0.9)
    noisy = _create("segmenter", "sim-sam").segment(img)
    impure = [m for m in noisy.levels["part"].masks if len(np.unique(img.truth.labels[m])) > 1]
    assert impure  # boundary noise and merges cross label borders
    assert noisy.levels["part"].scores.min() < ideal.levels["part"].scores.min()
    again = _create("segmenter", "sim-sam").segment(img)
    assert all(np.array_equal(a, b) for a, b in zip(noisy.levels["part"].masks, again.levels["part"].masks, strict=True))


def test_sim_sam_splits_the_whole_object_in_some_views_only(views):
    # Only the split corruption on: the object is either whole or cut at a part boundary.
    sam = _create("segmenter", "sim-sam", boundary_px=0.0, miss_prob=0.0, merge_prob=0.0)
    clip = _create("feature_extractor", "sim-clip", strength=0.0)
    whole_found = []
    for img in views:
        obj = img.truth.labels >= 10
        ious = [(m & obj).sum() / (m | obj).sum() for m in sam.segment(img).levels["whole"].masks]
        whole_found.append(max(ious) > 0.999)
        if not whole_found[-1]:  # split: two pieces that tile the object along part borders
            pieces = [m for m in sam.segment(img).levels["whole"].masks if (img.truth.labels[m] >= 10).all()]
            assert len(pieces) == 2 and np.array_equal(pieces[0] | pieces[1], obj) and not (pieces[0] & pieces[1]).any()
            # ... and sim-clip encodes only the larger piece as the object: the coarse object query
            # lights up part of the object in this view (the LangSplat failure).
            e = clip.embed_masks(img, np.stack(pieces))
            big = int(np.argmax([p.sum() for p in pieces]))
            q = clip.embed_text([img.truth.object_description])[0]
            assert e[big] @ q > 0.8 and e[1 - big] @ q < 0.5
    assert 0 < sum(whole_found) < len(views)


def test_sim_clip_text_embedding_handles_any_string_plurals_and_synonyms():
    clip = _create("feature_extractor", "sim-clip")
    E = clip.embed_text(["stems", "stem", "stalks", "leaves", "leaf", "blossoms", "flower heads",
                         "a bouquet of sunflowers", "sunflowers", "zorblax widget", "zorblax widgets"])
    S = E @ E.T
    assert S[0, 1] == pytest.approx(1.0, abs=1e-6) and S[3, 4] == pytest.approx(1.0, abs=1e-6)
    assert S[9, 10] == pytest.approx(1.0, abs=1e-6)     # a name no lexicon knows still matches its plural
    assert S[0, 2] > 0.35 and S[5, 6] > 0.35             # synonyms are near
    assert S[0, 3] < 0.2 and S[0, 5] < 0.2 and S[7, 5] < 0.2  # different parts are not
    assert S[7, 8] > 0.6
    extra = _create("feature_extractor", "sim-clip", extra_synonyms=[["zorblax", "gizmo"]])
    a, b = extra.embed_text(["zorblax", "gizmo"])
    c, d = clip.embed_text(["zorblax", "gizmo"])
    assert a @ b > 0.35 > c @ d


def test_sim_clip_mask_embeddings_name_what_the_mask_shows(views):
    img = views[2]
    ideal = _create("feature_extractor", "sim-clip", strength=0.0)
    names = ["a bouquet of sunflowers", "blossoms", "stems", "leaves", "gripper", "background"]
    T = ideal.embed_text(names)
    ids = [None, 10, 11, 12, 1, 0]
    masks = np.stack([img.truth.labels >= 10] + [img.truth.labels == i for i in ids[1:]])
    E = ideal.embed_masks(img, masks)
    assert list(np.argmax(E @ T.T, axis=1)) == list(range(len(names)))
    # Noisy: the same masks in several views are mostly right, not always, and differ per view.
    noisy = _create("feature_extractor", "sim-clip")
    hits, total, per_view = 0, 0, []
    for v in views:
        m = np.stack([v.truth.labels == i for i in (10, 11, 12)])
        if not m.reshape(3, -1).any(1).all():
            continue
        e = noisy.embed_masks(v, m)
        per_view.append(e[1])
        hits += int(np.sum(np.argmax(e @ T[1:4].T, axis=1) == np.arange(3)))
        total += 3
    assert 0.6 * total <= hits <= total
    assert float(per_view[0] @ per_view[1]) < 0.999


def _pc1_scores(X):
    """Scores on the first principal component of centred rows X (power iteration on the Gram
    matrix: LAPACK's eigh/svd thrash when the 2 cores are busy)."""
    G = X.astype(np.float64) @ X.T.astype(np.float64)
    v = np.random.default_rng(0).standard_normal(len(G))
    for _ in range(200):
        v = G @ v
        v /= np.linalg.norm(v)
    return v


def test_sim_dino_first_component_separates_foreground_mostly(views):
    def separated(dino, img):
        F = dino.dense(img)
        h, w, d = F.shape
        X = F.reshape(-1, d) - F.reshape(-1, d).mean(0)
        p = _pc1_scores(X)
        s = dino.options.stride
        fg = (img.truth.labels[: h * s, : w * s] >= 1).reshape(h, s, w, s).mean((1, 3)).ravel()
        return abs(np.corrcoef(p, fg)[0, 1]) > 0.8

    ideal = _create("feature_extractor", "sim-dino", strength=0.0)
    assert all(separated(ideal, v) for v in views)
    F = _create("feature_extractor", "sim-dino").dense(views[0])
    assert F.shape == (240 // 14, 320 // 14, 384) and F.dtype == np.float32
    noisy = _create("feature_extractor", "sim-dino", seed=3)
    assert sum(separated(noisy, v) for v in views) >= len(views) // 2


def test_sim_sam_with_join_dashes_reports_a_part_labelled_in_dashes_as_one_segment():
    """A rod thinner than a pixel is labelled in dashes (the centre rays miss it between them): 14 dashes of
    6 px, each under min_area_px, make one 84 px segment, as the image (which blends it into every pixel
    it crosses) shows it to SAM; two blocks of one label three pixels apart stay two."""
    from gautoao_plugins.sim.models import label_regions

    labels = np.zeros((60, 130), np.uint8)
    labels[30:50, 10:40] = 10  # a body
    for k in range(14):  # the rod, from the body's corner: dashes of 6 px with one-pixel gaps
        labels[20 + k // 7, 20 + 7 * k:26 + 7 * k] = 11
    labels[2:8, 2:30] = 12  # two blocks of one label, a 3 px gap between them: two regions
    labels[2:8, 33:60] = 12
    rod = labels == 11
    import cv2

    n, _, stats, _ = cv2.connectedComponentsWithStats(rod.astype(np.uint8), connectivity=8)
    assert n - 1 == 14 and stats[1:, cv2.CC_STAT_AREA].max() < 24  # alone, each dash is too small to report
    assert label_regions(rod, 24) == []  # sim-sam's default: connected regions only
    joined = label_regions(rod, 24, join_dashes=True)
    assert len(joined) == 1 and joined[0].sum() == rod.sum() == 84
    assert len(label_regions(labels == 12, 24, join_dashes=True)) == 2
    truth = GroundTruth(labels, 0, {0: "background", 10: "body", 11: "rod", 12: "tag"}, "a thing")
    rgb = np.full((60, 130, 3), 128, np.uint8)
    for join in (False, True):
        sam = _create("segmenter", "sim-sam", strength=0.0, join_dashes=join)
        masks = sam.segment(ImageInput(rgb, truth)).levels["part"].masks
        assert any(np.array_equal(m, rod) for m in masks) == join
