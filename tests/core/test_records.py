"""The stages' JSON records: scene meta.json, preprocess frames.json / report.json, run.json."""

from __future__ import annotations

import json

import pytest

from gautoao_core.errors import GautoaoError
from gautoao_core.pipeline import RunRecord
from gautoao_core.preprocess.records import FrameReport, FramesIndex, PreprocessReport
from gautoao_core.reconstruct.meta import SCENE_FORMAT, SceneMeta


def test_scene_meta_reads_older_scenes_and_refuses_newer_ones(tmp_path):
    path = tmp_path / "meta.json"
    # a scene from before schema_version: "version", no rasterizer record, a key no longer written
    path.write_text(json.dumps({"format": "gautoao-scene", "version": 1, "n_gaussians": 5, "removed_key": 1,
                                "camera_correction": [[1, 0, 0, 0.001], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}))
    meta = SceneMeta.read(path)
    assert meta.schema_version == 1 and meta.n_gaussians == 5 and meta.rasterizer is None
    assert meta.correction()[0, 3] == 0.001 and meta.fit.steps == 0 and meta.frames_used == []
    meta.write(path)
    data = json.loads(path.read_text())
    assert data["schema_version"] == SCENE_FORMAT and "version" not in data and "removed_key" not in data
    path.write_text(json.dumps({"schema_version": SCENE_FORMAT + 1}))
    with pytest.raises(GautoaoError, match="meta.json schema 2 is newer than this gautoao"):
        SceneMeta.read(path)
    path.write_text(json.dumps({"intrinsics": {"width": "wide"}}))
    with pytest.raises(GautoaoError, match=r"not a valid meta.json \(intrinsics\.width: .*reconstruct stage"):
        SceneMeta.read(path)


def test_frames_index_and_report_round_trip(tmp_path):
    entry = {"index": 0, "name": "frame_00000", "key": "k", "used": False, "reason": "no usable object mask",
             "n_masks": {"subpart": 0, "part": 0, "whole": 0}, "seconds": 0.5,
             "masks": [{"level": "whole", "kept": False, "reason": "R_d 0.20 < theta_d"}]}
    report = PreprocessReport(theta_d=0.6, frames=[FrameReport.model_validate(entry)])
    report.write(tmp_path / PreprocessReport.FILE)
    assert PreprocessReport.read(tmp_path / PreprocessReport.FILE) == report
    index = FramesIndex.model_validate({"frames": [{"index": 0, "name": "frame_00000", "used": False},
                                                   {"index": 1, "name": "frame_00001"}], "clip_dim": 8})
    assert [f.index for f in index.used()] == [1] and index.reused_from_cache == 0
    (tmp_path / FramesIndex.FILE).write_text(json.dumps({"frames": [{"index": "first", "name": "a"}]}))
    with pytest.raises(GautoaoError, match=r"frames.json \(frames\.0\.index: .*re-run the preprocess stage"):
        FramesIndex.read(tmp_path / FramesIndex.FILE)


def test_run_record_ignores_unknown_keys_and_writes_its_version(tmp_path):
    path = tmp_path / RunRecord.FILE
    path.write_text(json.dumps({"gautoao": "0.1.0", "stages": ["query"], "timings_s": {"query": 1.0}, "note": "x"}))
    rec = RunRecord.read(path)
    assert rec.complete(["query"]) and rec.schema_version == RunRecord.SCHEMA
    rec.write(path)
    assert json.loads(path.read_text())["schema_version"] == RunRecord.SCHEMA
