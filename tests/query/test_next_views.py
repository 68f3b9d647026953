"""Next best views (query/next_views.py): candidate poses from the wrist, the greedy choice, the views file."""

import json
from types import SimpleNamespace

import numpy as np
import pytest
from camera_rings import ring_pose

from gautoao_core.errors import GautoaoError
from gautoao_core.query import next_views as NV
from gautoao_core.query import views_evidence as VE


def test_candidates_turn_the_wrist_as_the_arm_kinematics_do():
    from gautoao_plugins.sim.kinematics import DHChain

    chain = DHChain(tcp_offset=0.12)
    q0 = np.radians([0.0, -90.0, 90.0, -90.0, -90.0, 0.0])
    joints = []
    for tilt in (0.0, 25.0):
        for w in (-60.0, 0.0, 60.0):
            q = q0.copy()
            q[4] += np.radians(tilt)
            q[5] += np.radians(w)
            joints.append(q)
    joints = np.stack(joints)
    T_W_E = np.stack([chain.fk(q) for q in joints])
    T_W_C = np.eye(4)
    T_W_C[:3, 3] = [0.5, 0.0, 0.3]
    lo, hi = np.full(6, -np.pi), np.full(6, np.pi)
    cands = NV.candidates(T_W_E, joints, T_W_C, (lo, hi), step_deg=30)
    assert len(cands) == 2 * 12  # one per (tilt, absolute wrist angle): turns from different frames coincide
    for c in cands:
        assert np.allclose(c.T_W_E, chain.fk(c.joints), atol=1e-9)  # T_W_E @ Rz(d) is the arm's own pose
        assert np.allclose(c.T_E_C, np.linalg.inv(c.T_W_E) @ T_W_C)
        assert (c.joints >= lo).all() and (c.joints <= hi).all()
    narrow = NV.candidates(T_W_E, joints, T_W_C, (lo, np.where(np.arange(6) == 5, np.radians(61), hi)), step_deg=30)
    assert max(c.joints[5] for c in narrow) <= np.radians(61) and len(narrow) < len(cands)


def test_a_wrist_that_does_not_turn_about_z_is_refused():
    joints = np.zeros((2, 6))
    joints[1, 5] = 0.5
    T = np.stack([np.eye(4), NV.rot_z(0.5)])
    T[1] = T[1] @ np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1.0]])  # plus 90 deg about x
    with pytest.raises(GautoaoError, match="z axis"):
        NV.candidates(T, joints, np.eye(4), (np.full(6, -7.0), np.full(6, 7.0)))


def _sphere(n: int = 300, radius: float = 0.02, centre=(0.0, 0.0, 0.0)):
    """Gaussians on a sphere, each flat along its outward normal: (means, quats, scales)."""
    rng = np.random.default_rng(0)
    p = rng.normal(size=(n, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    axis = np.cross([0.0, 0.0, 1.0], p)  # quaternions turning z (the thin axis) onto the outward normal
    half = np.arccos(np.clip(p[:, 2], -1, 1)) / 2
    quats = np.concatenate([np.cos(half)[:, None], np.sin(half)[:, None] * axis / np.maximum(
        np.linalg.norm(axis, axis=1, keepdims=True), 1e-12)], 1)
    return radius * p + np.asarray(centre), quats, np.tile([0.01, 0.01, 0.001], (n, 1))


def _context(means, quats, scales, seen_deg):
    scene = SimpleNamespace(means=means, quats=quats, scales=scales)
    return SimpleNamespace(scene=scene, T_E_C=np.stack([ring_pose(a) for a in seen_deg]), fit_views=None,
                           K=np.array([[80.0, 0, 48], [0, 80.0, 36], [0, 0, 1]]), width=96, height=72)


def _ring_candidates(angles):
    return [NV.Candidate(np.array([0, 0, 0, 0, 0, np.radians(a)]), np.eye(4), ring_pose(a), 0, float(a)) for a in angles]


def test_greedy_choice_looks_at_the_unseen_side():
    sc = _context(*_sphere(), seen_deg=[0.0, 20.0, 40.0])  # a one-sided capture
    res = SimpleNamespace(part_set=np.arange(300), mode="gautoao")
    feats = {"margin": 0.3, "contrast": 0.3, "object": 0.4, "views": 0.0, "spread": 0.0}
    cands = _ring_candidates(np.arange(0.0, 360.0, 30.0))
    # the shipped model: the ranking is the part's known surface, whatever weight the model gives the coverage
    views, after = NV.suggest(sc, res, feats, cands, 3)
    first = views[0]["wrist_change_deg"]
    assert 150 <= first <= 240  # opposite the seen arc
    assert all(v["wrist_change_deg"] not in (0.0, 30.0) for v in views)  # the captured side is known already
    known = [v["known_surface_after"] for v in views]
    gains = [v["surface_gain"] for v in views]
    assert known == sorted(known) and gains == sorted(gains, reverse=True) and gains[-1] > 0
    assert after == pytest.approx(views[-1]["confidence_after"], abs=1e-4)


def test_a_part_hidden_behind_another_surface_gains_nothing_from_that_side():
    means, quats, scales = _sphere(400, 0.015)
    wall = np.stack(np.meshgrid(np.linspace(-0.05, 0.05, 40), np.linspace(-0.05, 0.05, 40)), -1).reshape(-1, 2)
    occluder = np.column_stack([np.full(len(wall), 0.15), wall])  # a plane between the part and a camera at 0 deg
    all_means = np.concatenate([means, occluder])
    all_normals = np.concatenate([means / np.linalg.norm(means, axis=1, keepdims=True),
                                  np.tile([1.0, 0.0, 0.0], (len(occluder), 1))])
    K = np.array([[80.0, 0, 48], [0, 80.0, 36], [0, 0, 1]])
    T = np.stack([ring_pose(0.0), ring_pose(180.0)])
    bare = VE.surface_evidence(means, all_normals[:400], np.arange(400), T, K, 96, 72)
    hidden = VE.surface_evidence(all_means, all_normals, np.arange(400), T, K, 96, 72)
    assert (bare[0] > 0).mean() > 0.3 and hidden[0].max() == 0.0  # the wall hides the part from 0 deg
    assert np.allclose(hidden[1], bare[1])  # nothing in the way from 180 deg
    # the sphere hides its own far side: from one view, no more than its near half counts as seen
    assert 0.3 < (bare[1] > 0).mean() <= 0.6


def test_a_gain_is_the_rise_of_the_known_surface_and_shrinks_with_repeats():
    rng = np.random.default_rng(1)
    ev, each = rng.uniform(0, 2, 50), rng.uniform(0, 1, (4, 50))
    g = VE.gains(ev, each)
    assert np.allclose(g, [VE.known_surface(ev + x) - VE.known_surface(ev) for x in each])
    assert VE.gains(ev + each[0], each[:1])[0] < g[0]  # the same view again tells less


def test_views_files_are_checked(tmp_path):
    good = tmp_path / "v.json"
    good.write_text(json.dumps(NV.views_document([{"joints": [0.1] * 6}])))
    assert np.allclose(NV.load_views(good, 6)[0], 0.1)
    for bad, why in [("{", "JSON"), ('{"views": []}', "not a views file"),
                     (json.dumps(NV.views_document([{"joints": [0.1, "x"]}])), "view 0"),
                     (json.dumps(NV.views_document([{"joints": [0.1] * 5}])), "view 0")]:
        f = tmp_path / "bad.json"
        f.write_text(bad)
        with pytest.raises(GautoaoError, match=why):
            NV.load_views(f, 6)
