"""Three-level AMG and per-level de-duplication: the vectorised paths against the per-pair oracle."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gautoao_core.errors import ShapeError
from gautoao_core.masks import (
    AmgOptions,
    DedupOptions,
    dedup_masks,
    dedup_masks_reference,
    generate_masks,
    pairwise_intersections,
    point_grid,
    stability_scores,
)


@st.composite
def mask_sets(draw):
    """Random rectangles on small images, with exact and jittered duplicates and nested copies."""
    h, w = draw(st.integers(3, 24)), draw(st.integers(3, 70))  # widths past 64 span two packed words
    n = draw(st.integers(0, 14))
    masks = np.zeros((n, h, w), bool)
    for i in range(n):
        mode = draw(st.sampled_from(["rect", "dup", "inner", "empty", "noise"])) if i else "rect"
        if mode == "dup":
            masks[i] = masks[draw(st.integers(0, i - 1))]
            if draw(st.booleans()):
                masks[i, draw(st.integers(0, h - 1)), draw(st.integers(0, w - 1))] ^= True
        elif mode == "inner":
            ys, xs = np.nonzero(masks[draw(st.integers(0, i - 1))])
            if ys.size:
                masks[i, ys.min():ys.min() + max(1, (ys.max() - ys.min()) // 2 + 1), xs.min():xs.max() + 1] = True
        elif mode == "noise":
            seed = draw(st.integers(0, 2**16))
            masks[i] = np.random.default_rng(seed).random((h, w)) < 0.3
        elif mode == "rect":
            y0, x0 = draw(st.integers(0, h - 1)), draw(st.integers(0, w - 1))
            masks[i, y0:draw(st.integers(y0 + 1, h)), x0:draw(st.integers(x0 + 1, w))] = True
    scores = np.array([draw(st.sampled_from([0.5, 0.71, 0.8, 0.8, 0.9, 0.95, 1.0])) for _ in range(n)], np.float32)
    opts = DedupOptions(score_thresh=draw(st.sampled_from([0.0, 0.7])), iou_thresh=draw(st.sampled_from([0.3, 0.8])),
                        inner_thresh=draw(st.sampled_from([0.5, 0.9])), contain_thresh=draw(st.sampled_from([0.6, 0.85])))
    return masks, scores, opts


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mask_sets())
def test_vectorised_dedup_equals_loop_oracle(case):
    masks, scores, opts = case
    expected = dedup_masks_reference(masks, scores, opts)
    for method in ("packed", "matmul"):
        got = dedup_masks(masks, scores, opts, method=method)
        assert got.dtype == np.int64
        np.testing.assert_array_equal(got, expected)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 9), st.integers(1, 20), st.integers(1, 140), st.integers(0, 2**31 - 1))
def test_pairwise_intersections_match_direct_counts(m, h, w, seed):
    masks = np.random.default_rng(seed).random((m, h, w)) < 0.4
    direct = np.array([[np.count_nonzero(a & b) for b in masks] for a in masks])
    np.testing.assert_array_equal(pairwise_intersections(masks, "packed"), direct)
    np.testing.assert_array_equal(pairwise_intersections(masks, "matmul"), direct)


def _rect(h, w, y0, y1, x0, x1):
    m = np.zeros((h, w), bool)
    m[y0:y1, x0:x1] = True
    return m


def test_dedup_rules_on_hand_made_cases():
    h, w = 40, 40
    big = _rect(h, w, 0, 40, 0, 40)
    near_big = _rect(h, w, 0, 39, 0, 40)          # IoU 0.975 with big
    inner = _rect(h, w, 5, 15, 5, 15)             # fully inside big, covers 6% of it
    other = _rect(h, w, 0, 10, 30, 40)            # inside big too
    low = _rect(h, w, 20, 30, 20, 30)             # score below threshold
    masks = np.stack([near_big, big, inner, other, low])
    scores = np.array([0.9, 0.95, 0.99, 0.8, 0.6], np.float32)
    keep = dedup_masks(masks, scores)
    # big (0.95) outranks near_big (IoU > 0.8): near_big goes; inner and other lie inside big: they go;
    # low is under the 0.7 score threshold
    assert keep.tolist() == [1]
    # without big, near_big contains the two inner ones
    keep2 = dedup_masks(masks[[0, 2, 3]], scores[[0, 2, 3]])
    assert keep2.tolist() == [0]
    # two masks that only touch survive, in score order
    a, b = _rect(h, w, 0, 20, 0, 20), _rect(h, w, 15, 40, 15, 40)
    assert dedup_masks(np.stack([a, b]), np.array([0.8, 0.9], np.float32)).tolist() == [1, 0]
    # empty masks never survive
    assert dedup_masks(np.zeros((3, 4, 4), bool), np.ones(3, np.float32)).tolist() == []


def test_dedup_checks_inputs():
    with pytest.raises(ShapeError, match="bool"):
        dedup_masks(np.zeros((2, 4, 4), np.uint8), np.ones(2))
    with pytest.raises(ShapeError, match="scores"):
        dedup_masks(np.zeros((2, 4, 4), bool), np.ones(3))


def test_point_grid_and_stability():
    g = point_grid(4, 40, 80)
    assert g.shape == (16, 2) and g.dtype == np.float32
    np.testing.assert_allclose(g[0], [10.0, 5.0])            # cell centres: (0.125 * 80, 0.125 * 40)
    np.testing.assert_allclose(g[-1], [70.0, 35.0])
    logits = np.zeros((1, 2, 1, 4), np.float32)
    logits[0, 0] = [2.0, 2.0, 0.5, -3.0]  # > +1: 2 pixels, > -1: 3 pixels
    logits[0, 1] = -5.0
    np.testing.assert_allclose(stability_scores(logits, 0.0, 1.0), [[2 / 3, 0.0]])


class LabelDecoder:
    """A stand-in mask decoder that answers from a known three-level partition of the image.

    Point inside: logits +4 on its subpart / part / whole region, -4 elsewhere; outside: -4 everywhere.
    """

    def __init__(self, h=48, w=64):
        self.h, self.w = h, w
        self.whole = _rect(h, w, 8, 40, 8, 56)
        self.parts = [_rect(h, w, 8, 40, 8, 32), _rect(h, w, 8, 40, 32, 56)]
        self.subparts = [_rect(h, w, y0, y0 + 16, x0, x0 + 24) for y0 in (8, 24) for x0 in (8, 32)]
        self.calls = 0

    def __call__(self, points):
        self.calls += 1
        b = len(points)
        logits = np.full((b, 3, self.h, self.w), -4.0, np.float32)
        for i, (x, y) in enumerate(points):
            r, c = int(y), int(x)
            for k, regions in enumerate((self.subparts, self.parts, [self.whole])):
                for reg in regions:
                    if reg[r, c]:
                        logits[i, k][reg] = 4.0
        return logits, np.full((b, 3), 0.9, np.float32)


def _as_set(masks):
    return {m.tobytes() for m in masks}


def test_amg_maps_multimask_outputs_to_levels_and_dedups():
    dec = LabelDecoder()
    ms = generate_masks(dec, dec.h, dec.w, AmgOptions(points_per_side=16, points_per_batch=50))
    assert dec.calls == -(-256 // 50)
    assert _as_set(ms.levels["subpart"].masks) == _as_set(dec.subparts)
    assert _as_set(ms.levels["part"].masks) == _as_set(dec.parts)
    assert _as_set(ms.levels["whole"].masks) == _as_set([dec.whole])
    for lm in ms.levels.values():
        np.testing.assert_allclose(lm.scores, 0.9)  # stability 1 x predicted IoU 0.9


def test_amg_filters_on_predicted_iou_and_checks_decoder_shapes():
    dec = LabelDecoder()
    ms = generate_masks(dec, dec.h, dec.w, AmgOptions(points_per_side=8, pred_iou_thresh=0.95))
    assert all(len(lm) == 0 for lm in ms.levels.values())
    with pytest.raises(ShapeError, match="decoder logits"):
        generate_masks(lambda p: (np.zeros((len(p), 2, 4, 4), np.float32), np.zeros((len(p), 3))), 4, 4)


def test_bench_dedup_rows_small():
    from gautoao_core.benchmarks import dedup

    rows = dedup.run(json=True, n=25, repeats=1)
    assert dedup.run(json=True, quick=True)[0]["masks"] == 40
    assert [r["impl"].split(" ")[0] for r in rows] == ["per-pair", "vectorised", "vectorised"]
    assert len({r["kept"] for r in rows}) == 1 and all(r["seconds"] > 0 for r in rows)


def test_bench_dedup_cli_json(capsys):
    import json

    from gautoao_core.cli import main

    assert main(["bench", "dedup", "--quick", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert rows[0]["masks"] == 40 and rows[1]["speedup"] > 0
