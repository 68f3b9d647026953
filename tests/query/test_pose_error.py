"""Part pose error against synthetic point sets with a known offset and rotation, and the per-class
summaries of the evaluation."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gautoao_core.errors import ShapeError
from gautoao_core.query.evaluate import TaskEval, json_summary, summarise_classes, summarise_modes, table_markdown
from gautoao_core.query.pose import part_pose
from gautoao_core.query.pose_error import most_distinct_axis, pose_error


def _rot(axis, deg):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    t = np.radians(deg)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(t) * K + (1 - np.cos(t)) * K @ K


def _box(extents, n=4000, seed=0):
    return np.random.default_rng(seed).uniform(-0.5, 0.5, (n, 3)) * np.asarray(extents)


def _frame_of(points):
    return part_pose(points).T_E_O


@pytest.mark.parametrize("extents,rank", [((0.10, 0.01, 0.008), 0),   # a rod: its long axis
                                         ((0.06, 0.05, 0.004), 2),    # a plate: its normal
                                         ((0.08, 0.04, 0.01), 0)])    # a box: the most isolated variance
def test_known_offset_and_rotation_are_measured(extents, rank):
    true = _box(extents) + [0.01, -0.02, 0.15]
    c = true.mean(0)
    offset = np.array([0.003, 0.0, -0.004])  # 5 mm
    # tilt about an axis perpendicular to the compared one, so the compared axis turns by exactly 12 deg
    perp = np.eye(3)[(rank + 1) % 3]
    pred = (true - c) @ _rot(perp, 12.0).T + c + offset
    err = pose_error(_frame_of(pred), true)
    assert err.axis_rank == rank
    assert err.centroid_mm == pytest.approx(5.0, abs=1e-6)
    assert err.axis_deg == pytest.approx(12.0, abs=0.05)


def test_spin_about_the_compared_axis_and_sign_flips_cost_nothing():
    true = _box((0.12, 0.02, 0.01))
    T = _frame_of(true)
    spun = _frame_of(true @ _rot([1, 0, 0], 40.0).T)  # a rod turned about its own axis
    assert pose_error(spun, true).axis_deg == pytest.approx(0.0, abs=0.3)
    flipped = T.copy()
    flipped[:3, :2] *= -1  # still a rotation, every axis sign-flipped but z
    assert pose_error(flipped, true).axis_deg == pytest.approx(0.0, abs=1e-6)
    assert pose_error(T, true).centroid_mm == pytest.approx(0.0, abs=1e-9)


def test_a_swapped_axis_order_reads_as_90_degrees():
    true = _box((0.12, 0.02, 0.01))
    T = _frame_of(true)
    swapped = T.copy()
    swapped[:3, 0], swapped[:3, 1] = T[:3, 1], -T[:3, 0]  # x_O now points across the rod
    assert pose_error(swapped, true).axis_deg == pytest.approx(90.0, abs=1e-6)


def test_a_ball_has_no_axis():
    ball = np.random.default_rng(1).normal(size=(20000, 3)) * 0.01
    err = pose_error(np.eye(4), ball)
    assert err.axis_rank == -1 and np.isnan(err.axis_deg)
    assert err.centroid_mm == pytest.approx(np.linalg.norm(ball.mean(0)) * 1000)


@settings(max_examples=25, deadline=None)
@given(st.floats(1.0, 60.0), st.floats(-0.01, 0.01), st.integers(0, 1000))
def test_rotation_error_matches_for_any_tilt(deg, shift, seed):
    true = _box((0.09, 0.03, 0.006), n=3000, seed=seed)
    c = true.mean(0)
    pred = (true - c) @ _rot([0, 1, 0], deg).T + c + [shift, 0, 0]  # tilts x (largest) about y
    err = pose_error(_frame_of(pred), true)
    assert err.axis_rank in (0, 2)  # both x and z turn by deg about y; the truth picks the more isolated one
    assert err.axis_deg == pytest.approx(deg, abs=0.2)
    assert err.centroid_mm == pytest.approx(abs(shift) * 1000, abs=1e-6)


def test_most_distinct_axis_and_bad_input():
    assert most_distinct_axis(np.array([1.0, 0.1, 0.09])) == 0
    assert most_distinct_axis(np.array([1.0, 0.98, 0.01])) == 2
    assert most_distinct_axis(np.array([1.0, 0.99, 0.98])) == -1
    with pytest.raises(ShapeError):
        pose_error(np.eye(3), np.zeros((5, 3)))
    with pytest.raises(ShapeError, match="at least 3"):
        pose_error(np.eye(4), np.zeros((2, 3)))


def _task(cls, iou, pose_mm, mode="gautoao"):
    return TaskEval("t", "p", mode, views=[{"iou": iou, "hit": iou > 0.5}], iou3d=0.5, pose_mm=pose_mm,
                    pose_deg=2 * pose_mm, part_class=cls)


def test_per_class_summaries_split_the_tasks():
    evals = [_task("touching", 0.2, 1.0), _task("touching", 0.4, 3.0), _task("thin", 0.9, float("nan"))]
    by = summarise_classes(evals)
    assert list(by) == ["touching", "thin"]
    assert by["touching"]["miou"] == pytest.approx(30.0) and by["touching"]["accuracy"] == 0.0
    assert by["touching"]["pose_mm"] == pytest.approx(2.0) and by["touching"]["pose_deg_max"] == pytest.approx(6.0)
    assert by["thin"]["miou"] == pytest.approx(90.0) and np.isnan(by["thin"]["pose_mm"])
    summary = summarise_modes({"gautoao": {"default": evals}, "langsplat": {"default": [_task("thin", 0.1, 4.0, "langsplat")]}})
    assert summary["gautoao"]["default"]["miou"] == pytest.approx(50.0)
    js = json_summary(summary)
    assert set(js["gautoao"]["default"]["classes"]) == {"touching", "thin"}
    assert js["langsplat"]["default"]["classes"]["thin"]["pose_mm"] == pytest.approx(4.0)
    md = table_markdown(summary)
    assert "| gautoao | touching | 30.0 | 0.0 | 50.0 | 2.0 | 4.0 |" in md
    assert "| langsplat | thin | 10.0 |" in md
