"""A damaged preprocess cache in a run folder is rebuilt, never a traceback (found by tests/fuzz)."""

from __future__ import annotations

import json

import pytest
from log_capture import log_lines

from gautoao_core.cachefile import npz_arrays
from gautoao_core.config import load_config
from gautoao_core.pipeline import run_pipeline
from gautoao_core.preprocess.io import load_frame_features

CFG = {
    "stages": ["capture", "preprocess"],
    "capture": {"camera": {"plugin": "mock", "width": 32, "height": 24}, "arm": {"plugin": "mock"},
                "trajectory": {"steps": 2, "tilt_joint": None},
                "loop": {"settle_s": 0, "poll_s": 0, "frames_per_pose": 1}},
    "preprocess": {"segmenter": {"plugin": "mock"}, "clip": {"plugin": "mock-clip"}, "dino": {"plugin": "mock-dino"},
                   "isolation": {"center_E": [0, 0, 0], "radius_m": 0.3}, "dino_pca_dim": 2},
}


def _preprocess(reg, out, stages):
    with log_lines() as logs:
        run_pipeline(load_config(data={**CFG, "stages": stages}), reg, out)
    return logs


@pytest.mark.parametrize("name, content", [
    ("frames/frame_00000.json", b"\x89PNG\r\n\x1a\n not json"),  # not UTF-8
    ("frames/frame_00000.json", b"[1, 2]"),  # JSON, not an object
    ("dino_pca.npz", b""),  # truncated to nothing (EOFError in np.load)
    ("dino_pca.npz", b"PK\x03\x04 not a zip"),  # BadZipFile
    ("features/frame_00001.npz", b"\x93NUMPY not an archive"),
])
def test_a_damaged_cache_file_is_recomputed(mock_registry, tmp_path, name, content):
    out = tmp_path / "run"
    _preprocess(mock_registry, out, ["capture", "preprocess"])
    want = load_frame_features(out / "preprocess", "frame_00001").dino
    (out / "preprocess" / name).write_bytes(content)
    logs = _preprocess(mock_registry, out, ["preprocess"])
    assert any("frames usable" in line for line in logs)
    assert (load_frame_features(out / "preprocess", "frame_00001").dino == want).all()
    damaged = out / "preprocess" / name
    if damaged.suffix == ".json":  # rewritten and readable again
        assert json.loads(damaged.read_text())["name"] == "frame_00000"
    else:
        assert "key" in npz_arrays(damaged, "key")
