"""Preprocess caches (frames/*.json, features/*.npz, dino_pca.npz) are never trusted: a damaged one is
recomputed with a one-line note, and the result equals an undamaged run."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_stage import _run as _run_stage

from gautoao_core.preprocess.io import load_frame_features, load_frames_index


def _run(reg, out, stages):
    return _run_stage(reg, out, stages=stages, dino_pca_dim=2)


DAMAGE = {
    "truncated": lambda b: b[: len(b) // 2],
    "garbage": lambda b: b"\xff\x00 garbage" * 30,
    "empty": lambda b: b"",
}


@pytest.mark.parametrize("how", sorted(DAMAGE))
def test_damaged_preprocess_caches_are_recomputed(mock_registry, tmp_path, how):
    out = tmp_path / "run"
    _run(mock_registry, out, ["capture", "preprocess"])
    pre = out / "preprocess"
    want = {n: load_frame_features(pre, n).dino for n in ("frame_00000", "frame_00001", "frame_00002")}
    damaged = [pre / "frames" / "frame_00000.json", pre / "features" / "frame_00001.npz", pre / "dino_pca.npz"]
    for p in damaged:
        p.write_bytes(DAMAGE[how](p.read_bytes()))
    logs = _run(mock_registry, out, ["preprocess"])
    notes = [ln for ln in logs if "does not read" in ln]
    assert sorted(n.split()[1] for n in notes) == sorted(str(p) for p in damaged), logs
    assert all(n.endswith("rebuilding it") and "\n" not in n for n in notes)
    # frame 2 came from its cache; frames 0 and 1 were recomputed, all equal to the first run
    assert load_frames_index(pre).reused_from_cache == 1
    for n, d in want.items():
        np.testing.assert_array_equal(load_frame_features(pre, n).dino, d)


def test_a_frame_entry_of_the_wrong_shape_is_recomputed(mock_registry, tmp_path):
    out = tmp_path / "run"
    _run(mock_registry, out, ["capture", "preprocess"])
    entry = out / "preprocess" / "frames" / "frame_00002.json"
    key = json.loads(entry.read_text())["key"]
    entry.write_text(json.dumps({"key": key, "used": False}))  # the right key, but not an entry
    logs = _run(mock_registry, out, ["preprocess"])
    assert any(str(entry) in ln and "StaleCache" in ln for ln in logs), logs
    assert load_frames_index(out / "preprocess").reused_from_cache == 2
    assert json.loads(entry.read_text())["used"] is True
