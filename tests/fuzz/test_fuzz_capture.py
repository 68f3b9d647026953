"""Fuzz: a capture with damaged files (missing, truncated, garbage, another size, channel count or
bit depth, a symlink out of the folder, a folder in place of a file) given to a run (preprocess
reads every frame) exits 0 or 2, and the capture, the config and everything else outside the run
folder stay as they were.

Edits of the capture's JSON files are fuzzed by ``test_fuzz_capture_json.py``.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from fuzz_inputs import (
    apply_file_damage,
    check_property,
    file_damage,
    fuzz_settings,
    make_outside,
    preprocess_config,
    write_config,
)
from hypothesis import given
from hypothesis import strategies as st


def capture_files(capture: Path) -> list[str]:
    return sorted(str(p.relative_to(capture)) for p in capture.rglob("*") if p.is_file())


def capture_sandbox(tmp: Path, base_capture: Path) -> tuple[Path, Path, Path]:
    """(capture copy, config that preprocesses it, decoy outside) under ``tmp``."""
    cap = tmp / "capture"
    shutil.copytree(base_capture, cap)
    outside = make_outside(tmp)
    cfg = tmp / "cfg.yaml"
    write_config(cfg, preprocess_config(cap), outside)
    return cap, cfg, outside


@fuzz_settings(max_examples=40)
@given(data=st.data())
def test_damaged_capture_files_exit_0_or_2_and_write_only_the_run_folder(base_capture, data):
    damage = data.draw(st.lists(file_damage(capture_files(base_capture)), min_size=1, max_size=3), label="damage")
    with tempfile.TemporaryDirectory(prefix="gautoao-fuzz-") as t:
        tmp = Path(t)
        cap, cfg, outside = capture_sandbox(tmp, base_capture)
        for d in damage:
            apply_file_damage(cap, d, outside)
        check_property(["run", str(cfg), "--out", str(tmp / "run")], tmp, tmp / "run")
