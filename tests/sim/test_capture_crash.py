"""A capture killed between any two file operations, or stopped by a full disk, resumes to the
frames an uninterrupted capture writes (`gautoao capture ... --resume`, sim camera and arm)."""

from __future__ import annotations

import errno
import json
import shutil
from pathlib import Path
from typing import Any

import pytest
import yaml

import gautoao_core.capture.files as capture_mod  # the writer's every file goes through its atomic_write_bytes
from gautoao_core.capture import read_capture
from gautoao_core.cli import main

#: Clock readings: a resumed capture reads its frames at other instants.
CLOCK_KEYS = ("t_cam", "t_arm", "t_host_pose", "t_host_frame")
N_FRAMES = 3


class _Killed(BaseException):
    """Stands for SIGKILL: no handler of the capture catches it."""


def _config(tmp_path: Path) -> Path:
    cfg = {"name": "crash", "stages": ["capture"],
           "capture": {"camera": {"plugin": "sim", "width": 32, "height": 24, "noise_strength": 0.0,
                                  "supersample": 1, "clutter": False},
                       "arm": {"plugin": "sim", "noise_strength": 0.0},
                       "trajectory": {"wrist_start_deg": -60, "wrist_stop_deg": 60, "steps": N_FRAMES,
                                      "tilt_joint": None},
                       "loop": {"settle_s": 0, "poll_s": 0, "frames_per_pose": 1}}}
    path = tmp_path / "crash.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def _contents(root: Path) -> dict[str, Any]:
    """Every file of the capture's frames, byte for byte; the sidecar without clock readings."""
    out: dict[str, Any] = {str(p.relative_to(root)): p.read_bytes()
                           for p in sorted(root.rglob("*")) if p.is_file() and p.name != "gautoao_capture.json"
                           and p.name != "capture_summary.json"}
    side = json.loads((root / "gautoao_capture.json").read_text())
    for rec in side["frames"]:
        for key in CLOCK_KEYS:
            rec.pop(key)
    out["gautoao_capture.json"] = side
    return out


def _capture_ops(monkeypatch: pytest.MonkeyPatch, cfg: Path, out: Path) -> list[Path]:
    """Capture into ``out`` uninterrupted; the files written, in order (the summary excluded)."""
    from gautoao_plugins.sim.scene import reset_worlds

    real, written = capture_mod.atomic_write_bytes, []

    def counting(path: Path, data: bytes, **kw: Any) -> None:
        written.append(path)
        real(path, data, **kw)

    monkeypatch.setattr(capture_mod, "atomic_write_bytes", counting)
    reset_worlds()
    assert main(["capture", str(cfg), "--out", str(out)]) == 0
    monkeypatch.setattr(capture_mod, "atomic_write_bytes", real)
    return [p for p in written if p.name != "capture_summary.json"]


def _killed_at(monkeypatch: pytest.MonkeyPatch, cfg: Path, out: Path, snap: Path, k: int, torn: bool) -> None:
    """Capture into ``out`` and die at file operation ``k``; ``snap`` gets the folder as the kill left it.

    torn: die inside the operation, after its temporary file got half the data (before the rename).
    """
    from gautoao_plugins.sim.scene import reset_worlds

    real, state = capture_mod.atomic_write_bytes, {"n": 0, "dead": False}

    def killing(path: Path, data: bytes, **kw: Any) -> None:
        if state["dead"]:
            raise _Killed  # a dead process writes nothing more
        if state["n"] == k:
            state["dead"] = True
            if torn:
                path.parent.mkdir(parents=True, exist_ok=True)
                (path.parent / f".{path.name}.x1y2z3.tmp").write_bytes(data[: len(data) // 2])
            shutil.copytree(out, snap)
            raise _Killed
        state["n"] += 1
        real(path, data, **kw)

    monkeypatch.setattr(capture_mod, "atomic_write_bytes", killing)
    reset_worlds()
    with pytest.raises(_Killed):
        main(["capture", str(cfg), "--out", str(out)])
    monkeypatch.setattr(capture_mod, "atomic_write_bytes", real)


@pytest.mark.slow
def test_kill_between_every_file_operation_then_resume(tmp_path, monkeypatch, capsys):
    cfg = _config(tmp_path)
    ref = tmp_path / "ref"
    ops = _capture_ops(monkeypatch, cfg, ref)
    # labels.json, sidecar, transforms.json; then per frame: image, depth, labels, sidecar, transforms.json
    assert [p.name for p in ops[:3]] == ["labels.json", "gautoao_capture.json", "transforms.json"]
    assert len(ops) == 3 + 5 * N_FRAMES and ops[-1].name == "transforms.json"
    want = _contents(ref)
    assert len(read_capture(ref)) == N_FRAMES
    for k in range(len(ops)):
        for torn in (False, True):
            out, snap = tmp_path / f"run-{k}-{torn}", tmp_path / f"snap-{k}-{torn}"
            _killed_at(monkeypatch, cfg, out, snap, k, torn)
            state = f"killed at operation {k} ({ops[k].relative_to(ref)}, torn={torn})"
            # The arm stays where the kill left it: the resume must plan from the stored start pose.
            assert main(["capture", str(cfg), "--out", str(snap), "--resume"]) == 0, state
            assert _contents(snap) == want, state
            assert len(read_capture(snap)) == N_FRAMES
            assert not list(snap.rglob("*.tmp")), state
    capsys.readouterr()


def test_full_disk_stops_with_exit_2_and_the_frames_on_disk_resume(tmp_path, monkeypatch, capsys):
    from gautoao_plugins.sim.scene import reset_worlds

    cfg = _config(tmp_path)
    ref = tmp_path / "ref"
    ops = _capture_ops(monkeypatch, cfg, ref)
    assert ops[-4].parent.name == "depth"
    real, calls = capture_mod.atomic_write_bytes, []

    def filling(path: Path, data: bytes, **kw: Any) -> None:
        calls.append(path)
        if len(calls) > len(ops) - 4:  # the disk fills up at the last frame's depth image
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        real(path, data, **kw)

    out = tmp_path / "cap"
    monkeypatch.setattr(capture_mod, "atomic_write_bytes", filling)
    reset_worlds()
    capsys.readouterr()  # drop the reference capture's lines; -q keeps the stage lines out, so stderr holds the error alone
    assert main(["-q", "capture", str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "No space left on device: the disk is full" in err
    assert f"The {N_FRAMES - 1} frames already in {out} are complete and valid" in err and "--resume" in err
    *before, last = err.strip().splitlines()
    assert "Traceback" not in err and last.startswith("gautoao: error:")
    assert all("warning:" in line for line in before), before  # e.g. the summary the full disk kept out
    monkeypatch.setattr(capture_mod, "atomic_write_bytes", real)
    assert len(read_capture(out)) == N_FRAMES - 1
    assert main(["capture", str(cfg), "--out", str(out), "--resume"]) == 0
    assert _contents(out) == _contents(ref)
