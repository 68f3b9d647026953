"""`gautoao eval --json` end to end on one simulated object at a cut-down size, and `gautoao query`
on the built run (no refitting)."""

import json

from gautoao_core.cli import main

SMALL = ["-o", "capture.camera.width=96", "-o", "capture.camera.height=72", "-o", "capture.trajectory.steps=6",
         "-o", "reconstruct.iterations=40"]


def test_eval_json_and_query_on_built_scene(tmp_path, capsys):
    out = tmp_path / "eval"
    assert main(["eval", "--objects", "mug", "--strengths", "ideal", "--json", "--out", str(out), *SMALL]) == 0
    res = json.loads(capsys.readouterr().out)
    assert set(res) == {"gautoao", "langsplat"}
    for mode in res.values():
        v = mode["ideal"]
        assert 0 <= v["miou"] <= 100 and 0 <= v["accuracy"] <= 100 and v["n"] > 0
        assert v["pose_mm"] >= 0 and v["pose_mm_max"] >= v["pose_mm"]  # the part pose error
        (cls,) = v["classes"].values()  # one object: its class holds every task
        assert cls["n"] == v["n"] and cls["miou"] == v["miou"]
    saved = json.loads((out / "eval.json").read_text())
    tasks = {d["task"] for d in saved["detail"]}
    assert all("pose_mm" in d and "pose_deg" in d and d["class"] for d in saved["detail"])
    assert all(d["truth_gaussians"] > 0 for d in saved["detail"]) and saved["missing"] == []  # every mug part fitted
    assert len(tasks) >= 2  # the mug's labelled tasks
    assert "| gautoao |" in (out / "eval.md").read_text()
    run = out / "mug" / "ideal"
    assert main(["query", str(run), "--task", "hand it to a person", "--json"]) == 0
    ans = json.loads(capsys.readouterr().out)
    assert ans[0]["task"] == "hand it to a person" and ans[0]["part"] == "handle" and len(ans[0]["T_E_O"]) == 4
    assert (run / "results" / "hand-it-to-a-person" / "result.json").exists() and (run / "report.html").exists()
    page = (run / "report.html").read_text()
    assert page.count('<svg class="fit-curve"') == 2 and '<svg class="colour-bar"' in page  # loss, PSNR; heat scale
    # the answer's Gaussians alone, as a .splat: one 32-byte record per part Gaussian
    assert main(["export", str(run), "--format", "splat", "--part", "handle", "--out", str(tmp_path / "x")]) == 0
    assert (tmp_path / "x" / "hand-it-to-a-person.splat").stat().st_size == 32 * ans[0]["counts"]["part"] > 0
