"""LERF/LangSplat relevancy and the LangSplat 2D evaluation helpers."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from gautoao_core.errors import ShapeError
from gautoao_core.query import relevancy as rel


def reference_relevancy(features, positive, negatives, temperature=10.0):
    """The literal LERF formula, one feature at a time: min_k softmax(tau [phi.q, phi.n_k])[0]."""
    out = []
    q = positive / np.linalg.norm(positive)
    for phi in features.reshape(-1, features.shape[-1]).astype(np.float64):
        phi = phi / np.linalg.norm(phi)
        scores = []
        for n in negatives:
            n = n / np.linalg.norm(n)
            logits = temperature * np.array([phi @ q, phi @ n])
            e = np.exp(logits - logits.max())
            scores.append((e / e.sum())[0])
        out.append(min(scores))
    return np.array(out).reshape(features.shape[:-1])


def test_hand_derived_case_with_two_negatives():
    s = 1 / math.sqrt(2)
    q = np.array([1.0, 0.0, 0.0])
    negatives = np.array([[0.0, 1.0, 0.0], [s, s, 0.0]])
    # phi = e1: dots with q, n1, n2 are 1, 0, 1/sqrt2; the second pair gives the minimum.
    # phi = e2: dots 0, 1, 1/sqrt2; the first pair gives the minimum.
    # phi = 3 * e3 (not unit): dots 0, 0, 0 -> 1/2 for both pairs.
    feats = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 3.0]])
    expected = [
        min(math.exp(10) / (math.exp(10) + math.exp(0)), math.exp(10) / (math.exp(10) + math.exp(10 * s))),
        math.exp(0) / (math.exp(0) + math.exp(10)),
        0.5,
    ]
    got = rel.relevancy(feats, q, negatives)
    assert got.shape == (3,) and got.dtype == np.float32
    np.testing.assert_allclose(got, expected, rtol=1e-5)
    assert expected[0] == pytest.approx(1 / (1 + math.exp(-10 * (1 - s))))


def test_scale_of_features_and_queries_does_not_matter():
    rng = np.random.default_rng(0)
    f, q, n = rng.normal(size=(50, 8)), rng.normal(size=8), rng.normal(size=(4, 8))
    np.testing.assert_allclose(rel.relevancy(f * 7.0, q * 0.1, n * 3.0), rel.relevancy(f, q, n), rtol=1e-5)


@pytest.mark.parametrize("shape", [(200, 16), (9, 11, 16)])
def test_matches_the_literal_formula_per_gaussian_and_per_pixel(shape):
    rng = np.random.default_rng(1)
    f = rng.normal(size=shape).astype(np.float32)
    q, n = rng.normal(size=16), rng.normal(size=(4, 16))
    got = rel.relevancy(f, q, n, chunk=37)  # chunking must not change anything
    assert got.shape == shape[:-1]
    np.testing.assert_allclose(got, reference_relevancy(f, q, n), atol=1e-5)


def test_several_positives_and_torch_agree_with_numpy():
    rng = np.random.default_rng(2)
    f, qs, n = rng.normal(size=(6, 5, 32)), rng.normal(size=(3, 32)), rng.normal(size=(4, 32))
    got = rel.relevancy(f, qs, n)
    assert got.shape == (6, 5, 3)
    for p in range(3):
        np.testing.assert_allclose(got[..., p], reference_relevancy(f, qs[p], n), atol=1e-5)
    t = rel.relevancy(torch.tensor(f, dtype=torch.float64), torch.tensor(qs), torch.tensor(n))
    assert isinstance(t, torch.Tensor) and t.dtype == torch.float32
    np.testing.assert_allclose(t.numpy(), got, atol=1e-6)


def test_alternatives_take_the_best_of_the_negative_sets():
    """With alternative sets a feature must beat the negatives and one whole set: the relevancy is the
    best over the sets of the literal formula against the negatives plus that set (numpy and torch)."""
    rng = np.random.default_rng(3)
    f, q, n = rng.normal(size=(7, 9, 16)), rng.normal(size=16), rng.normal(size=(4, 16))
    sets = [rng.normal(size=(1, 16)), rng.normal(size=(3, 16))]
    got = rel.relevancy(f, q, n, alternatives=sets, chunk=11)
    want = np.maximum(*(reference_relevancy(f, q, np.concatenate([n, a])) for a in sets))
    np.testing.assert_allclose(got, want, atol=1e-5)
    assert (got > rel.relevancy(f, q, np.concatenate([n, *sets])) + 1e-3).any()  # not all negatives at once
    t = rel.relevancy(torch.tensor(f), torch.tensor(q), torch.tensor(n), alternatives=[torch.tensor(a) for a in sets])
    np.testing.assert_allclose(t.numpy(), got, atol=1e-6)
    np.testing.assert_allclose(rel.relevancy(f, q, n, alternatives=sets[:1]),
                               reference_relevancy(f, q, np.concatenate([n, sets[0]])), atol=1e-5)  # one set: a negative
    for bad in (np.zeros((0, 16)), np.zeros((2, 15)), np.zeros(16)):
        with pytest.raises(ShapeError, match="alternative negative set"):
            rel.relevancy(f, q, n, alternatives=[bad])


def test_zero_features_get_zero_relevancy():
    f = np.zeros((2, 4))
    f[1] = [1, 0, 0, 0]
    got = rel.relevancy(f, np.array([1.0, 0, 0, 0]), np.array([[0, 1.0, 0, 0]]))
    assert got[0] == 0.0 and got[1] > 0.99
    t = rel.relevancy(torch.zeros(3, 4), torch.ones(4), torch.eye(4)[:2])
    assert torch.all(t == 0)


def test_shape_errors():
    with pytest.raises(ShapeError, match="positives"):
        rel.relevancy(np.ones((3, 4)), np.ones(5), np.ones((2, 4)))
    with pytest.raises(ShapeError, match="negatives"):
        rel.relevancy(np.ones((3, 4)), np.ones(4), np.ones(4))


def test_canonical_negatives():
    assert rel.CANONICAL_NEGATIVES == ("object", "things", "stuff", "texture")


# --------------------------------------------------------------------------- 2D helpers


def naive_mean_filter(a, k):
    r = k // 2
    p = np.pad(a, r, mode="reflect")  # numpy "reflect" = OpenCV BORDER_REFLECT_101
    out = np.zeros_like(a)
    for y in range(a.shape[0]):
        for x in range(a.shape[1]):
            out[y, x] = p[y:y + k, x:x + k].mean()
    return out


def test_mean_filter_matches_a_naive_box_mean():
    a = np.random.default_rng(3).random((13, 17)).astype(np.float32)
    np.testing.assert_allclose(rel.mean_filter(a, 5), naive_mean_filter(a, 5), atol=1e-6)
    stack = rel.mean_filter(np.stack([a, 2 * a]), 5)
    np.testing.assert_allclose(stack[1], 2 * naive_mean_filter(a, 5), atol=1e-5)
    np.testing.assert_allclose(rel.blend_smooth(a, 5), 0.5 * (a + naive_mean_filter(a, 5)), atol=1e-6)


def test_scaled_kernel():
    assert rel.scaled_kernel(1264) == 29
    assert rel.scaled_kernel(320) == 7
    assert rel.scaled_kernel(10) == 1


def test_scaled_majority_radius_keeps_thin_parts_at_low_resolution():
    assert rel.scaled_majority_radius(1264) == 3 and rel.scaled_majority_radius(320) == 1
    assert rel.scaled_majority_radius(160) == 0
    # A 3 px wide part (a knife blade at 320 px) with a clean relevancy map: LangSplat's 7x7
    # window erases it, the scaled window keeps it.
    r = np.zeros((60, 80), np.float32)
    r[28:31, 10:70] = 1.0
    gt = r > 0.5
    k = rel.scaled_kernel(80)
    kept = rel.predict_mask(r, k, majority_radius=rel.scaled_majority_radius(320))
    erased = rel.predict_mask(r, k, majority_radius=3)
    assert rel.mask_iou(kept, gt) > 0.8 and rel.mask_iou(erased, gt) < 0.1


def test_minmax_and_threshold():
    n = rel.minmax_normalise(np.array([[2.0, 4.0], [6.0, 10.0]]))
    np.testing.assert_allclose(n, [[0, 0.25], [0.5, 1.0]], atol=1e-6)
    assert rel.threshold_mask(n).tolist() == [[False, False], [False, True]]
    assert not rel.minmax_normalise(np.full((3, 3), 5.0)).any()


def test_majority_filter_matches_a_naive_vote():
    m = np.random.default_rng(4).random((12, 15)) > 0.5
    r = 2
    want = np.zeros_like(m)
    for y in range(12):
        for x in range(15):
            win = m[max(0, y - r):y + r + 1, max(0, x - r):x + r + 1]
            want[y, x] = win.sum() * 2 > win.size
    assert np.array_equal(rel.majority_filter(m, r), want)


def test_iou_boxes_and_points():
    a = np.zeros((10, 10), bool)
    b = np.zeros((10, 10), bool)
    a[2:6, 2:6] = True  # 16 px
    b[4:8, 4:8] = True  # 16 px, 4 shared
    assert rel.mask_iou(a, b) == pytest.approx(4 / 28)
    assert math.isnan(rel.mask_iou(np.zeros((2, 2)), np.zeros((2, 2))))
    two = a.copy()
    two[8:10, 0:3] = True
    boxes = rel.boxes_from_mask(two)
    assert sorted(boxes.tolist()) == [[0, 8, 2, 9], [2, 2, 5, 5]]
    assert rel.boxes_from_mask(two, per_component=False).tolist() == [[0, 2, 5, 9]]
    assert rel.point_in_boxes(np.array([[5, 5]]), boxes)  # inclusive edge
    assert not rel.point_in_boxes(np.array([[7, 7]]), boxes)


def test_evaluate_view_picks_the_level_with_the_highest_peak():
    h, w = 40, 60
    yy, xx = np.mgrid[0:h, 0:w]
    gt = (abs(yy - 20) <= 6) & (abs(xx - 40) <= 8)
    rng = np.random.default_rng(5)
    noise = 0.45 + 0.05 * rng.random((h, w))
    good = noise.copy()
    good[gt] = 0.9  # the right region lights up at level 1
    wrong = noise.copy()
    wrong[5:15, 5:15] = 0.7  # level 0 lights up elsewhere, less strongly
    score = rel.evaluate_view(np.stack([wrong, good, noise]), gt, kernel=5)
    assert score.iou_level == 1 and score.loc_level == 1
    assert score.iou > 0.8 and score.hit
    assert score.level_iou[0] < 0.05
    only_wrong = rel.evaluate_view(wrong, gt, kernel=5)
    assert not only_wrong.hit and only_wrong.iou < 0.05
    summary = rel.summarise([score, only_wrong])
    assert summary["accuracy"] == 50.0 and summary["n"] == 2
    assert summary["miou"] == pytest.approx(50 * (score.iou + only_wrong.iou))
    with pytest.raises(ShapeError):
        rel.evaluate_view(np.zeros((2, 5, 5)), np.zeros((4, 4), bool))


class _ToyTextEncoder:
    """A stand-in text encoder: one fixed vector per known word."""

    vectors = {"stem": [3.0, 0, 0, 0], "object": [0, 1.0, 0, 0], "things": [0, 0, 1.0, 0],
               "stuff": [0, 0, 0, 1.0], "texture": [0, 1.0, 1.0, 0]}

    def embed_text(self, texts):
        return np.array([self.vectors[t] for t in texts], dtype=np.float32)


def test_text_embeddings_split_phrases_from_negatives():
    from gautoao_core.query.engine import text_embeddings

    (q,), n = text_embeddings(_ToyTextEncoder(), ["stem"], rel.CANONICAL_NEGATIVES)
    np.testing.assert_array_equal(q, [3, 0, 0, 0])
    np.testing.assert_array_equal(n, np.eye(4)[1:].tolist() + [[0, 1, 1, 0]])
    qs, _ = text_embeddings(_ToyTextEncoder(), ["stem", "stuff"], rel.CANONICAL_NEGATIVES)
    assert qs.shape == (2, 4)
    assert rel.relevancy(np.array([[1.0, 0, 0, 0]]), q, n)[0] > 0.99  # relevancy normalises the embeddings
    with pytest.raises(ShapeError, match="at least one phrase"):
        text_embeddings(_ToyTextEncoder(), [], rel.CANONICAL_NEGATIVES)

    class _Short(_ToyTextEncoder):
        def embed_text(self, texts):
            return super().embed_text(texts)[:-1]

    with pytest.raises(ShapeError, match="text embeddings: expected shape 5x"):
        text_embeddings(_Short(), ["stem"], rel.CANONICAL_NEGATIVES)


def test_gautoao_map_is_normalised_inside_the_object():
    from gautoao_core.query.evaluate import normalise_inside

    r = np.full((6, 8), 0.9)  # outside the object: high raw relevancy, which must not count
    r[1:5, 1:4] = 0.5  # object, not the part
    r[1:5, 4:7] = [0.55, 0.6, 0.7]  # object, the part gets stronger to the right
    cover = np.zeros((6, 8))
    cover[1:5, 1:7] = 1.0
    cover[1, 1] = 0.6  # a fringe pixel of the object: kept, weighted by its coverage
    m = normalise_inside(r, cover)
    assert m[~(cover > 0)].max() == 0  # outside the object nothing is relevant
    assert m[2, 1:4] == pytest.approx([0, 0, 0]) and m[2, 6] == pytest.approx(1.0)
    assert m[2, 4] == pytest.approx(0.25) and m[1, 1] == pytest.approx(0.0)
    # thresholded at 0.7 as LangSplat's protocol does, the raw map (over the image) would take the
    # whole object, since 0.5 / 0.7 of the image's range is above it; inside the object it is the part
    assert (m >= 0.7).sum() == 4 and ((r * cover) / (r * cover).max() >= 0.7).sum() > 20
    assert not normalise_inside(r, np.zeros_like(cover)).any()
