"""`gautoao check PATH`: every problem of a capture or run folder listed with its fix, exit 0 or 2."""

from __future__ import annotations

import json
import re

import numpy as np
import yaml
from test_capture_format import _write

from gautoao_core.cli import main


def _problems(err: str) -> list[str]:
    return re.findall(r"^  \d+\. (.*)$", err, flags=re.M)


def test_good_capture_is_ok(tmp_path, capsys):
    _write(tmp_path / "c", labels=True)
    assert main(["check", str(tmp_path / "c")]) == 0
    out = capsys.readouterr().out
    assert "3 frames 16x12, arm poses, labels (1 parts, 0 tasks)" in out and "ok:" in out


def test_capture_with_three_problems_lists_all_three(tmp_path, capsys):
    root = tmp_path / "c"
    _write(root, labels=True)
    tf = json.loads((root / "transforms.json").read_text())
    tf["frames"][0]["file_path"] = "../elsewhere/frame_00000.png"
    (root / "transforms.json").write_text(json.dumps(tf))
    (root / "depth" / "frame_00002.png").unlink()
    (root / "labels.json").write_text(json.dumps({"object": "mug", "parts": ["handle"]}))
    assert main(["check", str(root)]) == 2
    err = capsys.readouterr().err
    problems = _problems(err)
    assert len(problems) == 3 and "3 problems" in err, err
    assert "frame 0: file_path '../elsewhere/frame_00000.png' leads outside the capture folder" in err
    assert "labels.json: 'parts' must be an object" in err
    assert "frame 2 (images/frame_00002.png): depth file" in err and "is missing" in err
    assert err.count("fix: ") == 3


def test_not_a_capture_nor_a_run(tmp_path, capsys):
    (tmp_path / "x").mkdir()
    assert main(["check", str(tmp_path / "x")]) == 2
    assert "neither a capture folder" in capsys.readouterr().err


def _tiny_scene(scene_dir, n_gaussians_in_meta, frames_used):
    from gautoao_core.reconstruct.gaussians import GaussianModel
    from gautoao_core.reconstruct.scene import save_scene

    n = 4
    model = GaussianModel(np.zeros((n, 3), np.float32), np.tile(np.float32([1, 0, 0, 0]), (n, 1)),
                          np.zeros((n, 3), np.float32), np.zeros(n, np.float32), np.zeros((n, 3), np.float32))
    save_scene(scene_dir, model, None, {"n_gaussians": n_gaussians_in_meta, "frames_used": frames_used})


def test_run_folder(tmp_path, capsys):
    cap = tmp_path / "c"
    _write(cap, labels=True)
    cfg = tmp_path / "run.yaml"
    cfg.write_text(f"name: t\nstages: [capture]\ncapture: {{input: {cap}}}\n")
    run = tmp_path / "run"
    assert main(["run", str(cfg), "--out", str(run)]) == 0
    _tiny_scene(run / "scene", 4, ["frame_00000", "frame_00002"])
    meta = json.loads((run / "run.json").read_text())
    meta["timings_s"]["reconstruct"] = 1.0
    (run / "run.json").write_text(json.dumps(meta))
    capsys.readouterr()
    assert main(["check", str(run)]) == 0
    out = capsys.readouterr().out
    assert "stages finished: capture, reconstruct" in out and "3 frames 16x12" in out and "ok:" in out
    # Spoil three things: a plugin option, the scene against its PLY, the scene against the capture.
    data = yaml.safe_load((run / "config.yaml").read_text())
    data["capture"]["camera"]["width"] = 1
    (run / "config.yaml").write_text(yaml.safe_dump(data))
    _tiny_scene(run / "scene", 5, ["frame_00000", "frame_00007"])
    assert main(["check", str(run)]) == 2
    err = capsys.readouterr().err
    problems = _problems(err)
    assert len(problems) == 3, err
    assert "config.yaml: capture.camera.width" in problems[0]
    assert "n_gaussians is 5 but the PLY has 4 Gaussians" in err
    assert "frames_used lists ['frame_00007']" in err
    (run / "run.json").write_text("{ torn")
    assert main(["check", str(run)]) == 2
    assert "run.json: not valid JSON" in capsys.readouterr().err


def test_interrupted_capture_is_ok_and_the_leftover_record_is_named(tmp_path, capsys):
    root = tmp_path / "c"
    _write(root)
    tf = json.loads((root / "transforms.json").read_text())
    tf["frames"] = tf["frames"][:2]  # killed between the last frame's sidecar and transforms.json
    (root / "transforms.json").write_text(json.dumps(tf))
    assert main(["check", str(root)]) == 0
    out = capsys.readouterr().out
    assert "2 frames 16x12" in out and "holds 1 record beyond the last frame" in out and "--resume removes it" in out
