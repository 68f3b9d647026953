"""The calibrated confidence (query/confidence.py): its pieces against known numbers, and on a small
simulated mug scene it drops with a quarter of the views, for a part seen from one side only and
when the object phrase names another object."""

import copy
import json
from pathlib import Path

import numpy as np
import pytest
from camera_rings import ring

from gautoao_core.errors import GautoaoError
from gautoao_core.query import confidence as C

TINY = ["capture.camera.width=96", "capture.camera.height=72", "capture.trajectory.steps=6",
        "reconstruct.iterations=40", "query.heatmap_views=0"]


def _blob(n=200, seed=0):
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(n, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    return 0.02 * p, p  # points on a 2 cm sphere and their outward normals


K = np.array([[80.0, 0, 48], [0, 80.0, 36], [0, 0, 1]])


def test_view_coverage_counts_views_and_sides():
    means, normals = _blob()
    around = C.view_coverage(means, normals, ring(12), K, 96, 72)
    one_side = C.view_coverage(means, normals, ring(12, 0, 60), K, 96, 72)
    quarter = C.view_coverage(means, normals, ring(3), K, 96, 72)
    assert around.spread > 0.9 and one_side.spread < 0.1          # a full ring vs a 60 degree arc
    assert around.n_views == pytest.approx(4 * quarter.n_views, rel=0.05)
    away = ring(1)
    away[0, :3, :3] = away[0, :3, :3] @ np.diag([-1.0, 1.0, -1.0])  # the camera turned its back on the part
    assert C.view_coverage(means, normals, away, K, 96, 72).n_views == 0
    far = ring(4, radius=40.0)                                   # a part of a few pixels counts in proportion
    assert C.view_coverage(means, normals, far, K, 96, 72).n_views < 0.1 * C.view_coverage(means, normals, ring(4), K, 96, 72).n_views


def test_a_thin_or_small_part_has_fewer_pixels_and_a_smaller_share():
    from types import SimpleNamespace

    rng = np.random.default_rng(0)
    wide = rng.normal(size=(300, 3)) * [0.03, 0.02, 0.002]
    thin = rng.normal(size=(300, 3)) * [0.03, 0.002, 0.002]
    T = ring(6)
    for name, pts in (("wide", wide), ("thin", thin)):
        sc = SimpleNamespace(scene=SimpleNamespace(means=pts), T_E_C=T, fit_views=None, K=K)
        half = C.size_features(sc, SimpleNamespace(part_set=np.arange(150), object_set=np.arange(300)))
        whole = C.size_features(sc, SimpleNamespace(part_set=np.arange(300), object_set=np.arange(300)))
        assert half["share"] == pytest.approx(np.log(0.5)) and whole["share"] == 0.0
        if name == "wide":
            wide_px = whole["pixels"]
    assert whole["pixels"] < wide_px - 1.5             # a tenth of the width: e^-2.3 of the area
    d = np.linalg.norm(T[:, :3, 3], axis=1).mean()
    area = (K[0, 0] / d) ** 2 * (4 * 0.03) * (4 * 0.02) * np.pi / 4
    assert np.exp(wide_px) - 1 == pytest.approx(area, rel=0.15)


def test_normals_are_the_axis_of_least_extent():
    quats = np.array([[1.0, 0, 0, 0], [np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0]])  # identity; 90 deg about x
    scales = np.array([[1.0, 1.0, 0.1], [1.0, 1.0, 0.1]])
    n = C.gaussian_normals(quats, scales)
    assert np.allclose(np.abs(n), [[0, 0, 1], [0, 1, 0]], atol=1e-9)


def test_ece_and_logistic_fit_on_known_data():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(4000, 2))
    p_true = 1 / (1 + np.exp(-(0.5 + 2.0 * x[:, 0] - 1.0 * x[:, 1])))
    y = rng.random(4000) < p_true
    w = C.fit_logistic(x, y, l2=0.0)
    assert np.allclose(w, [0.5, 2.0, -1.0], atol=0.2)
    assert C.expected_calibration_error(p_true, y) < 0.03
    assert C.expected_calibration_error(np.clip(p_true + 0.3, 0, 1), y) > 0.15  # over-confident
    rows = C.reliability(np.array([0.05, 0.15, 0.15]), np.array([0, 1, 0]), bins=10)
    assert [(r["n"], r["accuracy"]) for r in rows] == [(1, 0.0), (2, 0.5)]


def test_the_shipped_model_loads_and_a_bad_one_is_refused(tmp_path):
    m = C.shipped_model()
    assert set(m.weights) == {"gautoao", "langsplat"} and m.meta.get("fit_objects")
    assert all(set(m.weights[mode]) == set(C.PARTS) for mode in m.weights)
    bad = tmp_path / "m.json"
    bad.write_text(json.dumps({"weights": {"gautoao": {"gate": {"bias": 0}}}}))
    with pytest.raises(GautoaoError, match="lacks the regression"):
        C.ConfidenceModel.load(bad)
    bad.write_text(json.dumps({"weights": {"gautoao": {"gate": {"bias": 0}, "part": {"bias": 0, "colour": 1}}}}))
    with pytest.raises(GautoaoError, match="unknown features"):
        C.ConfidenceModel.load(bad)
    bad.write_text(json.dumps({"weights": {"gautoao": {"bias": 0, "margin": 1}}}))  # one regression, not two
    with pytest.raises(GautoaoError, match="not a confidence model"):
        C.ConfidenceModel.load(bad)


def test_the_model_is_the_gate_times_the_part_and_its_logit_ranks_sure_answers():
    m = C.ConfidenceModel({"gautoao": {"gate": {"bias": -1.0, "object": 10.0}, "part": {"bias": 0.0, "margin": 4.0}}}, {})
    f = {"object": 0.3, "margin": 0.25}
    assert m.predict(f, "gautoao") == pytest.approx(1 / (1 + np.exp(-2.0)) * 1 / (1 + np.exp(-1.0)))
    p = m.predict(f, "gautoao")
    assert m.logit(f, "gautoao") == pytest.approx(np.log(p / (1 - p)))
    sure, surer = {"object": 5.0, "margin": 10.0}, {"object": 5.0, "margin": 11.0}
    assert m.predict(sure, "gautoao") == m.predict(surer, "gautoao") == 1.0   # p rounds to 1 ...
    assert np.isfinite(m.logit(sure, "gautoao")) and m.logit(surer, "gautoao") > m.logit(sure, "gautoao")  # ... the logit still ranks
    with pytest.raises(GautoaoError, match="no coefficients for mode 'langsplat'"):
        m.logit(f, "langsplat")


def test_selector_agreement_is_the_share_naming_the_part():
    from gautoao_plugins.selectors.fixed import FixedSelector

    sels = [("a", FixedSelector("handle")), ("b", FixedSelector("body")), ("c", FixedSelector("handle"))]
    assert C.selector_agreement(sels, "a mug", "hand it over", "handle", ["handle", "body"], None) == pytest.approx(2 / 3)
    assert C.selector_agreement(sels[:1], "a mug", "hand it over", "body", ["handle", "body"], None) == 1.0


# ----------------------------------------------------------------------------- on a simulated scene
@pytest.fixture(scope="module")
def mug(tmp_path_factory):
    """The mug at a cut-down size: its full run and one rebuilt from a quarter of the training views."""
    from gautoao_core.batch.config import base_data
    from gautoao_core.benchmarks.confidence import collect_object
    from gautoao_core.config import apply_overrides, load_config
    from gautoao_core.pipeline import run_pipeline
    from gautoao_core.registry import load_registry

    root = tmp_path_factory.mktemp("conf") / "mug"
    reg = load_registry()
    base = apply_overrides(base_data(None), TINY)
    run_pipeline(load_config(data=apply_overrides(copy.deepcopy(base), ["capture.camera.object=mug", "stages=[capture]"])), reg,
                 root)
    data = apply_overrides(copy.deepcopy(base), ["capture.camera.object=mug", f"capture.input={root / 'capture'}"])
    records = collect_object(data, reg, root, "mug", "default", every=6, variants=("full", "quarter"))
    return root, data, reg, records


def _context(mug):
    from gautoao_core.config import load_config, resolve
    from gautoao_core.query.stage import scene_context

    root, data, reg, _ = mug
    cfg = load_config(data=data)
    resolve(cfg, reg, stages=["preprocess", "reconstruct", "query"])
    return scene_context(root / "default" / "scene", root / "capture", reg, cfg.preprocess.clip, cfg.reconstruct.splatter,
                         cfg.query), cfg


@pytest.mark.slow
def test_confidence_drops_with_a_quarter_of_the_views(mug):
    recs = [r for r in mug[3] if r["kind"] == "true" and r["mode"] == "gautoao"]
    full = {r["task"]: r for r in recs if r["variant"] == "full"}
    quarter = {r["task"]: r for r in recs if r["variant"] == "quarter"}
    assert set(full) == set(quarter) and len(full) >= 2
    for t in full:
        assert quarter[t]["features"]["views"] < full[t]["features"]["views"] - 0.3
    drop = np.mean([full[t]["p"] - quarter[t]["p"] for t in full])
    assert drop > 0.05, {t: (full[t]["p"], quarter[t]["p"]) for t in full}


@pytest.mark.slow
def test_confidence_drops_for_a_part_seen_from_one_side(mug):
    from gautoao_core.benchmarks.confidence import variant_drops
    from gautoao_core.query.answer import run_query

    sc, cfg = _context(mug)
    fitted = list(sc.fit_views)
    one_side = sorted(set(fitted) - set(variant_drops(sc.T_E_C, fitted, "one-side")))
    assert 0 < len(one_side) < len(fitted) / 2
    for t in sc.tasks:
        all_sides = run_query(sc, sc.description, t["part"], cfg.query).info["confidence"]
        sc.fit_views = one_side
        seen_once = run_query(sc, sc.description, t["part"], cfg.query).info["confidence"]
        sc.fit_views = fitted
        assert seen_once["features"]["spread"] < all_sides["features"]["spread"] - 0.3
        assert seen_once["p"] < all_sides["p"] - 0.02, (t, all_sides, seen_once)


@pytest.mark.slow
def test_confidence_drops_when_the_object_phrase_names_something_else(mug):
    from gautoao_core.query.answer import run_query

    sc, cfg = _context(mug)
    for t in sc.tasks:
        for mode in ("gautoao", "langsplat"):
            right = run_query(sc, sc.description, t["part"], cfg.query, mode=mode)
            wrong = run_query(sc, "a claw hammer", t["part"], cfg.query, mode=mode)
            assert wrong.confidence < right.confidence - 0.3, (t, mode, right.info["confidence"], wrong.info["confidence"])
    wrong_recs = [r for r in mug[3] if r["kind"] == "wrong-object"]
    assert wrong_recs and all(not any(r["hits"]) for r in wrong_recs)


@pytest.mark.slow
def test_answer_and_result_json_carry_the_calibrated_confidence(mug, tmp_path):
    from gautoao_core.api import Scene

    root = mug[0]
    scene = Scene.load(root / "default")
    task = scene.context.tasks[0]["task"]
    ans = scene.answer(None, task, out=tmp_path / "r")
    info = ans.query.info["confidence"]
    assert ans.confidence == pytest.approx(info["p"]) and info["selector_agreement"] == 1.0
    assert ans.confidence == pytest.approx(C.score(info["features"], ans.mode), abs=1e-3)
    saved = json.loads((tmp_path / "r" / "result.json").read_text())
    assert saved["confidence"] == pytest.approx(ans.confidence, abs=1e-4)
    assert Path(tmp_path / "r" / "result.json").exists()


@pytest.mark.slow
def test_suggested_views_are_captured_and_the_old_frames_come_from_the_cache(mug, tmp_path):
    import shutil

    import yaml

    from gautoao_core.capture import read_capture
    from gautoao_core.cli import main
    from gautoao_core.config import load_config
    from gautoao_core.pipeline import run_pipeline
    from gautoao_core.query.next_views import load_views

    root, data, reg, _ = mug
    run = root / "default"
    task = read_capture(root / "capture", verify="none").ground_truth.tasks[1].task
    views_file = tmp_path / "views.json"
    assert main(["suggest-views", str(run), "--task", task, "--count", "2", "--step-deg", "45", "--out", str(views_file)]) == 0
    doc = json.loads(views_file.read_text())
    assert len(doc["views"]) == 2 and doc["predicted_confidence"] >= doc["confidence"]
    cap = tmp_path / "capture"
    shutil.copytree(root / "capture", cap)
    before = len(read_capture(cap, verify="none"))
    cfg = tmp_path / "capture.yaml"
    cap_data = copy.deepcopy(data)
    cap_data["capture"].pop("input")
    cfg.write_text(yaml.safe_dump({**cap_data, "stages": ["capture"]}))
    assert main(["capture", str(cfg), "--out", str(cap), "--views", str(views_file)]) == 2  # --views needs --resume
    assert main(["capture", str(cfg), "--out", str(cap), "--resume", "--views", str(views_file)]) == 0
    after = read_capture(cap, verify="none")
    assert len(after) == before + 2
    T_W_C = np.asarray(after.T_W_C)
    for frame, view, q in zip(after.frames[before:], doc["views"], load_views(views_file), strict=True):
        assert np.allclose(frame.joints, q, atol=1e-9)
        predicted = np.linalg.inv(np.asarray(view["T_W_E"])) @ T_W_C  # where suggest-views expected the camera
        assert np.abs(frame.T_E_C[:3, 3] - predicted[:3, 3]).max() < 0.01
    rebuilt = tmp_path / "run"
    shutil.copytree(run / "preprocess", rebuilt / "preprocess")
    d = copy.deepcopy(data)
    d["capture"]["input"] = str(cap)
    run_pipeline(load_config(data={**d, "stages": ["preprocess"]}), reg, rebuilt)
    index = json.loads((rebuilt / "preprocess" / "frames.json").read_text())
    assert index["reused_from_cache"] == before and len(index["frames"]) == before + 2


@pytest.mark.slow
def test_a_low_confidence_result_gets_suggested_views_in_result_json_and_the_report(mug, tmp_path):
    from gautoao_core.api import Scene
    from gautoao_core.query.report import write_report
    from gautoao_core.query.result import ResultRecord

    scene = Scene.load(mug[0] / "default")
    task, part = scene.context.tasks[0]["task"], scene.context.tasks[0]["part"]
    sure = scene.answer(None, task, out=tmp_path / "sure")
    unsure = scene.answer("a claw hammer", task, part=part, out=tmp_path / "unsure")  # the phrase names another object
    assert unsure.confidence < 0.5 <= sure.confidence
    assert json.loads((tmp_path / "sure" / "result.json").read_text())["suggested_views"] is None
    saved = ResultRecord.read(tmp_path / "unsure" / "result.json")
    assert saved.suggested_views is not None
    views = saved.suggested_views["views"]
    assert len(views) == 6 and (tmp_path / "unsure" / "views.json").exists()
    page = write_report(tmp_path, [saved], [tmp_path / "unsure"], capture_views=[]).read_text()
    table = page.split("<table class='suggested-views'>")[1].split("</table>")[0]
    assert "data-level='low'" in page and table.count("<tr><td>") == 6


def _synthetic_records(seed=1, objects=("a", "b", "c", "d", "e"), per_object=160):
    """Records drawn from a known model: the hit rate follows margin and views on the held object;
    a phrase naming another object (object feature below zero) never hits."""
    rng = np.random.default_rng(seed)
    recs = []
    for obj in objects:
        for k in range(per_object):
            own = k % 3 != 0
            f = {"margin": rng.normal(0, 0.3), "contrast": rng.normal(0.2, 0.05),
                 "object": rng.normal(0.3, 0.05) if own else rng.normal(-0.15, 0.05), "views": rng.uniform(0.5, 2),
                 "spread": rng.uniform(0, 1), "pixels": rng.uniform(2, 6), "share": rng.uniform(-3, 0)}
            p = 1 / (1 + np.exp(-(-2 + 6 * f["margin"] + 1.0 * f["views"]))) if own else 0.0
            recs.append({"object": obj, "strength": ["default", "doubled"][k % 5 == 0], "mode": ["gautoao", "langsplat"][k % 2],
                         "kind": "true" if own else "wrong-object", "features": f,
                         "hits": [bool(h) for h in rng.random(3) < p]})
    return recs


def test_monotone_fit_keeps_flagged_weights_non_negative():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(3000, 2))
    y = rng.random(3000) < 1 / (1 + np.exp(-(1.5 * x[:, 0] - 1.0 * x[:, 1])))
    free = C.fit_logistic_monotone(x, y, np.array([True, False]))
    assert free[1] > 1 and free[2] < -0.5                   # the unflagged column keeps its negative weight
    held = C.fit_logistic_monotone(x, y, np.array([True, True]))
    assert held[1] > 1 and held[2] == 0.0                   # the flagged one is left out, not turned negative


def test_the_gate_and_part_model_are_calibrated_on_objects_not_fitted():
    from gautoao_core.benchmarks import confidence as B

    recs = _synthetic_records()
    model = B.fit_model(recs)
    for mode in ("gautoao", "langsplat"):
        w = model.weights[mode]
        assert w["gate"]["object"] > 5 and w["part"]["margin"] > 3 and w["part"]["views"] > 0.4
        assert all(v >= 0 for k, v in w["part"].items() if k in B.MONOTONE)
    wrong = {**recs[0]["features"], "object": -0.2}
    assert model.predict(wrong, "gautoao") < 0.05 < model.predict({**wrong, "object": 0.3}, "gautoao")
    p = B.cross_validated(recs)
    assert len(p) == sum(len(r["hits"]) for r in recs)
    report = B.calibration_report(recs, p)
    assert {"gautoao", "langsplat", "all", "own object: gautoao", "own object: all", "doubled",
            "own object: doubled"} <= set(report)
    own = [r for r in recs if r["kind"] == "true"]
    assert report["own object: all"]["views"] == 3 * len(own)
    assert report["own object: all"]["ece"] < 0.06 and report["all"]["ece"] < 0.05
    few = report["own object: doubled"]                    # a fifth of the records: a larger floor, by sampling alone
    assert 0 < report["all"]["ece_floor"] < few["ece_floor"] and few["ece"] < few["ece_floor"] + 0.05
    # a part model blind to margin and views is calibrated on average only: on the sure answers it is off
    blind = B.cross_validated(recs, part=("object",))
    _, y = B.view_rows(recs, ())
    sure = np.array([r["kind"] == "true" and r["features"]["margin"] > 0.3 for r in recs for _ in r["hits"]])
    assert abs(blind[sure].mean() - y[sure].mean()) > 0.2 > abs(p[sure].mean() - y[sure].mean()) + 0.1


def test_fit_needs_queries_naming_another_object():
    from gautoao_core.benchmarks import confidence as B

    with pytest.raises(GautoaoError, match="another object"):
        B.fit_model([r for r in _synthetic_records() if r["kind"] == "true"])


def test_fit_command_scores_held_out_objects(tmp_path, capsys):
    from gautoao_core.benchmarks.confidence import RECORDS
    from gautoao_core.cli import main

    recs = _synthetic_records(objects=("a", "b", "c", "d"))
    (tmp_path / RECORDS).write_text(json.dumps({"records": recs}))
    own_views = {m: 3 * sum(r["kind"] == "true" and r["mode"] == m for r in recs) for m in ("gautoao", "langsplat")}
    before = C.MODEL_FILE.read_bytes()
    assert main(["confidence", "fit", str(tmp_path), "--test-objects", "d", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["weights"]["gautoao"]["part"]["margin"] > 3 and out["weights"]["gautoao"]["gate"]["object"] > 2
    assert out["report"]["all"]["views"] == 480 and out["report"]["all"]["ece"] < 0.08
    assert out["report"]["own object: all"]["views"] == sum(own_views.values()) // 4
    assert main(["confidence", "fit", str(tmp_path), "--markdown", str(tmp_path / "cv.md")]) == 0  # leave one out
    text = capsys.readouterr().out
    assert "Leave one object out over a, b, c, d" in text and f"| own object: gautoao | {own_views['gautoao']} |" in text
    assert (tmp_path / "cv.md").read_text() in text
    assert C.MODEL_FILE.read_bytes() == before  # nothing written without --write
    assert main(["confidence", "fit", str(tmp_path), "--test-objects", "a", "b", "c", "d"]) == 2  # nothing left to fit on
