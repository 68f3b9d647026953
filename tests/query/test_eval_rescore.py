"""`gautoao eval --rescore`: the fits an evaluation left behind are scored again with other query
options, without preprocessing or fitting, and refused when they are not this config's fits."""

import json
import shutil

import pytest
import yaml

from gautoao_core.cli import main
from gautoao_core.errors import GautoaoError
from gautoao_core.query.eval_runner import evaluate_parts

SMALL = ["capture.camera.width=96", "capture.camera.height=72", "capture.trajectory.steps=6",
         "reconstruct.iterations=40"]


def _eval(out, *extra):
    args = ["eval", "--objects", "mug", "--strengths", "ideal", "--json", "--out", str(out)]
    return main([*args, *[a for o in SMALL for a in ("-o", o)], *extra])


@pytest.mark.slow
def test_rescore_repeats_the_figures_of_the_fit_and_follows_the_query_options(tmp_path, capsys):
    out = tmp_path / "eval"
    assert _eval(out) == 0
    first = json.loads(capsys.readouterr().out)
    scene = out / "mug" / "ideal" / "scene"
    stamps = {p.name: p.stat().st_mtime_ns for p in scene.iterdir()}
    assert _eval(out, "--rescore") == 0
    assert json.loads(capsys.readouterr().out) == first  # the same fit, the same query: the same figures
    assert json.loads((out / "eval.json").read_text())["rescored"] is True
    assert _eval(out, "--rescore", "-o", "query.two_stage.part_threshold=0.95") == 0
    stricter = json.loads(capsys.readouterr().out)
    assert stricter["langsplat"]["ideal"]["iou3d"] != first["langsplat"]["ideal"]["iou3d"]  # the query options apply
    assert _eval(out, "--rescore", "-o", "reconstruct.iterations=41") == 2  # another fit's options: refused
    assert "was made with other 'reconstruct' options; run the evaluation without --rescore" in capsys.readouterr().err
    fitted = {p.name: p.stat().st_mtime_ns for p in scene.iterdir() if p.name in stamps}
    assert fitted == stamps  # nothing of the fit was rewritten

    # A copy of the evaluation elsewhere, as an older version wrote it: no capture digest in run.json
    # and no reconstruct.fit.coarse (an option added since) in config.yaml. The same figures.
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    run = copy / "mug" / "ideal"
    record = json.loads((run / "run.json").read_text())
    digest = record.pop("capture_sha256")
    assert digest and len(digest) == 64
    (run / "run.json").write_text(json.dumps(record))
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    assert cfg["capture"]["input"] == str(out / "mug" / "capture")
    del cfg["reconstruct"]["fit"]["coarse"]
    (run / "config.yaml").write_text(yaml.safe_dump(cfg))
    assert _eval(copy, "--rescore") == 0
    assert json.loads(capsys.readouterr().out) == first
    # With the original gone, nothing says the copy's capture is the one that was fitted: refused ...
    out.rename(tmp_path / "moved")
    assert _eval(copy, "--rescore") == 2
    assert "is of another capture than" in capsys.readouterr().err
    # ... unless run.json records its digest, as this version writes it.
    (run / "run.json").write_text(json.dumps({**record, "capture_sha256": digest}))
    assert _eval(copy, "--rescore") == 0
    assert json.loads(capsys.readouterr().out) == first
    # Another capture in its place (one pose moved) is refused.
    tf_path = copy / "mug" / "capture" / "transforms.json"
    tf = json.loads(tf_path.read_text())
    tf["frames"][0]["transform_matrix"][0][3] += 0.01
    tf_path.write_text(json.dumps(tf))
    assert _eval(copy, "--rescore") == 2
    assert "is of another capture than" in capsys.readouterr().err


def test_rescore_refuses_what_it_cannot_score(tmp_path, capsys):
    assert main(["eval", "--rescore", "--objects", "mug"]) == 2
    assert "give --out" in capsys.readouterr().err
    with pytest.raises(GautoaoError, match="has no capture of mug; run the evaluation without --rescore"):
        evaluate_parts({}, tmp_path / "empty", objects=["mug"], strengths=["ideal"], rescore=True)
