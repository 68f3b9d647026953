"""Fuzz: edits of a capture's JSON files (transforms.json, gautoao_capture.json, labels.json: values
of another type, deleted keys, duplicated frames, escaping file paths) exit 0 or 2.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from fuzz_inputs import apply_file_damage, check_property, file_damage, fuzz_settings, json_edit, write_json_edits
from hypothesis import given
from hypothesis import strategies as st
from test_fuzz_capture import capture_files, capture_sandbox

JSON_FILES = ("transforms.json", "gautoao_capture.json", "labels.json")


@fuzz_settings(max_examples=40)
@given(data=st.data())
def test_capture_json_edits_exit_0_or_2_and_write_only_the_run_folder(base_capture, data):
    docs = {n: json.loads((base_capture / n).read_text()) for n in JSON_FILES if (base_capture / n).exists()}
    name = data.draw(st.sampled_from(sorted(docs)), label="json file")
    edits = data.draw(st.lists(json_edit(docs[name]), min_size=1, max_size=3), label="json edits")
    damage = data.draw(st.lists(file_damage(capture_files(base_capture)), max_size=1), label="file damage")
    with tempfile.TemporaryDirectory(prefix="gautoao-fuzz-") as t:
        tmp = Path(t)
        cap, cfg, outside = capture_sandbox(tmp, base_capture)
        write_json_edits(cap, name, edits, outside)
        for d in damage:
            apply_file_damage(cap, d, outside)
        check_property(["run", str(cfg), "--out", str(tmp / "run")], tmp, tmp / "run")
