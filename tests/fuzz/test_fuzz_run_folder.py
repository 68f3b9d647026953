"""Fuzz: a damaged run folder (config.yaml, run.json, the preprocess cache) re-run or resumed exits
0 or 2 and changes nothing outside it (the capture it reads included)."""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path

from fuzz_inputs import (
    apply_file_damage,
    check_property,
    file_damage,
    fuzz_settings,
    json_edit,
    make_outside,
    preprocess_config,
    write_config,
    write_json_edits,
)
from hypothesis import given
from hypothesis import strategies as st


def _json_files(run: Path) -> list[str]:
    return sorted(str(p.relative_to(run)) for p in run.rglob("*.json"))


@fuzz_settings(max_examples=30)
@given(data=st.data())
def test_damaged_run_folder_exits_0_or_2_and_keeps_the_capture(base_capture, base_run, data):
    files = sorted(str(p.relative_to(base_run)) for p in base_run.rglob("*") if p.is_file())
    name = data.draw(st.sampled_from(_json_files(base_run)), label="json file")
    edits = data.draw(st.lists(json_edit(json.loads((base_run / name).read_text())), max_size=3), label="json edits")
    damage = data.draw(st.lists(file_damage(files), max_size=2), label="file damage")
    resume = data.draw(st.booleans(), label="--resume")
    with tempfile.TemporaryDirectory(prefix="gautoao-fuzz-") as t:
        tmp = Path(t)
        run, cap = tmp / "run", tmp / "capture"
        shutil.copytree(base_run, run)
        shutil.copytree(base_capture, cap)
        outside = make_outside(tmp)
        cfg = tmp / "cfg.yaml"
        write_config(cfg, preprocess_config(cap), outside)
        write_json_edits(run, name, edits, outside)
        for d in damage:
            apply_file_damage(run, d, outside)
        check_property(["run", str(cfg), "--out", str(run), *(["--resume"] if resume else [])], tmp, run)
