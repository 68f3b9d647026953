"""Run and capture folders: refused before anything is written, created exclusively, locked."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from gautoao_core.folders import LOCK_FILE, folder_lock, new_numbered_dir


def _snapshot(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` (hidden ones aside) with its bytes."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and not p.name.startswith(".")}


def _hold_lock_in_child(folder: Path) -> subprocess.Popen:
    """A second process that holds ``folder``'s lock until its stdin closes."""
    code = textwrap.dedent(f"""
        import sys
        from pathlib import Path
        from gautoao_core.folders import folder_lock
        with folder_lock(Path({str(folder)!r})):
            print("locked", flush=True)
            sys.stdin.read()
    """)
    child = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert child.stdout is not None and child.stdout.readline().strip() == "locked"
    return child


def test_another_config_into_an_existing_run_is_refused_before_writing(cli, cfg, tmp_path, capsys):
    out = tmp_path / "run"
    assert cli(["run", str(cfg), "--out", str(out)]) == 0
    before = _snapshot(out)
    capsys.readouterr()
    assert cli(["run", str(cfg), "--out", str(out), "-o", "capture.camera.width=20"]) == 2
    assert "already holds a capture" in capsys.readouterr().err
    assert _snapshot(out) == before  # config.yaml included


def test_resume_with_other_camera_options_is_refused_and_keeps_provenance(cli, cfg, tmp_path, capsys):
    out = tmp_path / "run"
    assert cli(["run", str(cfg), "--out", str(out), "-o", "capture.camera.fail_after=1"]) == 0
    before = _snapshot(out)
    assert len(json.loads((out / "capture" / "gautoao_capture.json").read_text())["frames"]) == 1
    capsys.readouterr()
    assert cli(["run", str(cfg), "--out", str(out), "--resume", "-o", "capture.camera.width=20"]) == 2
    err = capsys.readouterr().err
    assert "cannot resume, capture.camera differs" in err and "width: 16 -> 20" in err
    assert _snapshot(out) == before
    # The same options resume (fail_after is a camera option too, so it stays).
    assert cli(["run", str(cfg), "--out", str(out), "--resume", "-o", "capture.camera.fail_after=1"]) == 0


def test_capture_resume_refuses_other_camera_options_not_other_arm_options(cli, cfg, tmp_path, capsys):
    out = tmp_path / "scan"
    assert cli(["capture", str(cfg), "--out", str(out), "-o", "capture.camera.fail_after=1"]) == 0
    before = _snapshot(out)
    assert cli(["capture", str(cfg), "--out", str(out), "--resume", "-o", "capture.camera.fail_after=2"]) == 2
    assert "capture.camera differs" in capsys.readouterr().err and _snapshot(out) == before
    # Arm options (speed, connection settings after a fault) may change on resume.
    assert cli(["capture", str(cfg), "--out", str(out), "--resume", "-o", "capture.camera.fail_after=1",
                "-o", "capture.arm.limit_deg=300"]) == 0


@pytest.mark.parametrize("command", ["run", "capture"])
def test_a_non_empty_unrelated_folder_is_refused(cli, cfg, tmp_path, capsys, command):
    out = tmp_path / "photos"
    out.mkdir()
    (out / "holiday.jpg").write_bytes(b"\xff\xd8 not ours")
    assert cli([command, str(cfg), "--out", str(out)]) == 2
    assert "is not empty and is not a" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["holiday.jpg"]


@pytest.mark.parametrize("command", ["run", "capture"])
def test_out_pointing_at_a_file_is_exit_2(cli, cfg, tmp_path, capsys, command):
    target = tmp_path / "notes.txt"
    target.write_text("keep me")
    assert cli([command, str(cfg), "--out", str(target)]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
    assert target.read_text() == "keep me"
    below = target / "run"  # a folder above it is a file
    assert cli([command, str(cfg), "--out", str(below)]) == 2
    assert "is a file" in capsys.readouterr().err


def test_an_empty_folder_and_a_folder_with_only_stage_outputs_are_used(cli, cfg, tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert cli(["run", str(cfg), "--out", str(empty)]) == 0
    partial = tmp_path / "partial"
    (partial / "preprocess").mkdir(parents=True)
    assert cli(["run", str(cfg), "--out", str(partial)]) == 0
    assert (partial / "config.yaml").exists() and (partial / "capture" / "transforms.json").exists()


def test_default_run_folders_are_numbered_and_a_bad_config_leaves_none(cli, cfg, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli(["run", str(cfg), "-o", "capture.arm.limit_deg=-1"]) == 2
    assert not (tmp_path / "runs").exists()
    assert cli(["run", str(cfg)]) == 0 and cli(["run", str(cfg)]) == 0
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == ["folders-001", "folders-002"]


def test_default_run_folders_of_concurrent_processes_differ(tmp_path):
    go = tmp_path / "go"
    code = textwrap.dedent(f"""
        import time
        from pathlib import Path
        from gautoao_core.folders import new_numbered_dir
        while not Path({str(go)!r}).exists():
            time.sleep(0.001)
        for _ in range(15):
            print(new_numbered_dir(Path({str(tmp_path / "runs")!r}), "run"))
    """)
    procs = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True) for _ in range(2)]
    time.sleep(0.5)  # both interpreters started and waiting
    go.touch()
    got = [p.communicate(timeout=60)[0].split() for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert len(got[0]) == len(got[1]) == 15
    assert set(got[0]).isdisjoint(got[1])  # no folder handed to both
    assert len(list((tmp_path / "runs").iterdir())) == 30


def test_new_numbered_dir_skips_taken_numbers(tmp_path):
    (tmp_path / "r-001").mkdir()
    (tmp_path / "r-002").write_text("a file takes the number too")
    assert new_numbered_dir(tmp_path, "r") == tmp_path / "r-003"


def test_a_run_in_use_by_another_process_is_refused(cli, cfg, tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    child = _hold_lock_in_child(out)
    try:
        assert cli(["run", str(cfg), "--out", str(out)]) == 2
        assert f"is in use by pid {child.pid}" in capsys.readouterr().err
        assert not (out / "config.yaml").exists()
    finally:
        child.communicate("", timeout=30)
    assert cli(["run", str(cfg), "--out", str(out)]) == 0  # the lock went with the process


def test_two_capture_resumes_on_one_folder_do_not_both_proceed(cli, cfg, tmp_path, capsys):
    out = tmp_path / "scan"
    assert cli(["capture", str(cfg), "--out", str(out), "-o", "capture.camera.fail_after=1"]) == 0
    before = _snapshot(out)
    with folder_lock(out):  # the first `capture --resume`, still running
        assert cli(["capture", str(cfg), "--out", str(out), "--resume", "-o", "capture.camera.fail_after=1"]) == 2
        assert f"in use by pid {os.getpid()}" in capsys.readouterr().err
    assert _snapshot(out) == before
    assert (out / LOCK_FILE).exists()


def test_the_run_lock_is_held_while_the_stages_run(cli, cfg, tmp_path, monkeypatch):
    out = tmp_path / "run"
    seen: list[int] = []

    def probe(ctx):
        seen.append(cli(["run", str(cfg), "--out", str(out)]))  # a second run meanwhile

    monkeypatch.setattr("gautoao_core.pipeline._stage_fn", lambda name: probe)
    assert cli(["run", str(cfg), "--out", str(out)]) == 0
    assert seen == [2]


def test_a_lock_file_that_is_a_symlink_is_refused_and_its_target_kept(cli, cfg, tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    target = tmp_path / "precious.txt"
    target.write_text("not a pid")
    (out / LOCK_FILE).symlink_to(target)
    assert cli(["run", str(cfg), "--out", str(out)]) == 2
    assert "cannot open the lock file" in capsys.readouterr().err
    assert target.read_text() == "not a pid"


def test_a_run_folder_entry_of_the_wrong_kind_is_exit_2(cli, cfg, tmp_path, capsys):
    out = tmp_path / "run"
    (out / "config.yaml").mkdir(parents=True)  # a folder where the run writes its config
    assert cli(["run", str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "config.yaml" in err and "Is a directory" in err and err.count("\n") == 1
