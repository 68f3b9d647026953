"""result.json through its record: round trip, files from before the schema version, refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gautoao_core.errors import GautoaoError
from gautoao_core.query.result import RESULT_FILE, AnswerSource, Counts, ResultRecord, read_results


def _record(**kw) -> ResultRecord:
    fields = dict(object="a mug", task="pour water", part="handle", part_source="given", part_raw="handle",
                  mode="gautoao", level="subpart", T_E_O=np.eye(4).tolist(), T_W_O=None, extents_m=[0.01, 0.02, 0.03],
                  confidence=0.7, counts=Counts(gaussians=10, object=5, part=2), timings_s={"query_s": 0.1},
                  query_info={"seed_E": [0.0, 0.0, 0.0]}, pose={"n_points": 2},
                  source=AnswerSource(path="/cap", frames=4), versions={"gautoao": "0.1.0"})
    return ResultRecord(**{**fields, **kw})


def test_round_trip_and_folder_listing(tmp_path):
    rec = _record()
    rec.write(tmp_path / "pour-water" / RESULT_FILE)
    _record(task="hand it over", part="body").write(tmp_path / "hand-it-over" / RESULT_FILE)
    data = json.loads((tmp_path / "pour-water" / RESULT_FILE).read_text())
    assert data["schema_version"] == ResultRecord.SCHEMA and data["source"] == {"path": "/cap", "frames": 4,
                                                                                 "T_E_object": None}
    assert "grasp" not in data
    assert [(d.name, r.part) for d, r in read_results(tmp_path)] == [("hand-it-over", "body"), ("pour-water", "handle")]
    assert read_results(tmp_path)[1][1] == rec


def test_a_file_from_before_the_schema_version_reads_its_grasp_as_the_source(tmp_path):
    data = _record().model_dump(mode="json")
    del data["schema_version"], data["source"]
    data["grasp"] = {"capture": "/old/cap", "frames": 7}
    (tmp_path / RESULT_FILE).write_text(json.dumps(data))
    rec = ResultRecord.read(tmp_path / RESULT_FILE)
    assert rec.source == AnswerSource(path="/old/cap", frames=7) and rec.schema_version == 1


def test_bad_and_newer_files_are_refused_with_the_fix(tmp_path):
    path = tmp_path / RESULT_FILE
    data = _record().model_dump(mode="json")
    path.write_text(json.dumps({**data, "confidence": "high"}))
    with pytest.raises(GautoaoError, match=r"not a valid result.json \(confidence: .*gautoao query"):
        ResultRecord.read(path)
    path.write_text(json.dumps({**data, "schema_version": ResultRecord.SCHEMA + 1}))
    with pytest.raises(GautoaoError, match="newer than this gautoao"):
        ResultRecord.read(path)
    path.write_text("{")
    with pytest.raises(GautoaoError, match="not valid JSON .*gautoao query"):
        ResultRecord.read(path)
    with pytest.raises(GautoaoError, match="is missing"):
        ResultRecord.read(tmp_path / "absent.json")
