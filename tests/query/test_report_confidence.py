"""report.html shows each answer's calibrated confidence with its evidence and, when it is low, the
suggested views from result.json."""

from __future__ import annotations

import re

import numpy as np

from gautoao_core.query.report import write_report
from gautoao_core.query.result import ResultRecord


def _result(confidence: float, views: list[dict] | None, unavailable: str | None = None) -> ResultRecord:
    T = np.eye(4).tolist()
    res = {"object": "a mug", "task": "pour water", "part": "handle", "part_source": "expert", "mode": "gautoao",
           "level": "subpart", "confidence": confidence, "extents_m": [0.01, 0.02, 0.03], "T_E_O": T, "T_W_O": None,
           "counts": {"gaussians": 900, "object": 300, "part": 40}, "timings_s": {},
           "query_info": {"confidence": {"p": confidence, "features": {"margin": 0.21, "spread": 0.05},
                                         "selector_agreement": 1.0}},
           "part_raw": "handle", "pose": {}, "source": {"path": None, "frames": 0}, "versions": {}}
    if views is not None:
        res["suggested_views"] = {"file": "views.json", "predicted_confidence": 0.71, "views": views}
    if unavailable is not None:
        res["suggested_views"] = {"unavailable": unavailable}
    return ResultRecord.model_validate(res)


def test_low_confidence_lists_the_suggested_views(tmp_path):
    views = [{"joints": [0.0, -1.0, 1.0, -1.0, -1.0, np.pi / 2], "wrist_change_deg": 90.0, "from_frame": 3,
              "confidence_after": 0.5 + 0.1 * k} for k in range(2)]
    page = write_report(tmp_path, [_result(0.2, views)], [tmp_path / "results" / "pour-water"], capture_views=[]).read_text()
    block = re.search(r"<div class='confidence'.*?</div>", page, re.S).group(0)
    assert "data-confidence='0.2000'" in block and "data-level='low'" in block
    assert "<th>margin</th><td>+0.210</td>" in block and "<th>spread</th><td>+0.050</td>" in block
    rows = re.findall(r"<tr><td>(\d+)</td><td>([^<]+)</td><td>(\d+)</td><td>([^<]+)</td><td>([^<]+)</td></tr>", block)
    assert [(r[0], r[2], r[3].split()[-1], r[4]) for r in rows] == [("0", "3", "90.0", "0.50"), ("1", "3", "90.0", "0.60")]
    assert "--resume --views" in block and "0.71" in block


def test_a_confident_answer_has_no_views_and_a_missing_capture_says_why(tmp_path):
    page = write_report(tmp_path, [_result(0.9, None)], [tmp_path / "r"], capture_views=[]).read_text()
    assert "data-level='ok'" in page and "suggested-views" not in page
    res = _result(0.1, None, unavailable="the run has no capture folder")
    page = write_report(tmp_path, [res], [tmp_path / "r"], capture_views=[]).read_text()
    assert "data-level='low'" in page and "No suggested views: the run has no capture folder" in page
