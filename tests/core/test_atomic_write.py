"""Atomically written files get the mode a plain open() gives (0666 & ~umask), not mkstemp's 0600."""

from __future__ import annotations

import os
import stat
import sys

import pytest

from gautoao_core.capture import atomic_write_bytes, atomic_write_json

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX file modes")


@pytest.fixture
def umask():
    old = os.umask(0o022)
    yield os.umask
    os.umask(old)


@pytest.mark.parametrize("mask", [0o022, 0o077, 0o002])
def test_atomic_writes_respect_the_umask(tmp_path, umask, mask):
    umask(mask)
    plain = tmp_path / "plain.txt"
    with open(plain, "wb") as f:
        f.write(b"x")
    atomic_write_bytes(tmp_path / "a.bin", b"data")
    atomic_write_bytes(tmp_path / "b.bin", b"data", durable=False)
    atomic_write_json(tmp_path / "c.json", {"k": 1})
    want = 0o666 & ~mask
    assert stat.S_IMODE(plain.stat().st_mode) == want
    for name in ("a.bin", "b.bin", "c.json"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == want, name
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bin", "b.bin", "c.json", "plain.txt"]  # no temp left


def test_a_rewrite_gets_the_current_umask_and_replaces_the_content(tmp_path, umask):
    umask(0o077)
    p = tmp_path / "report.md"
    atomic_write_bytes(p, b"old")
    umask(0o022)
    atomic_write_bytes(p, b"new")
    assert p.read_bytes() == b"new" and stat.S_IMODE(p.stat().st_mode) == 0o644


def test_a_failed_write_leaves_no_temporary_file(tmp_path, umask):
    with pytest.raises(TypeError):
        atomic_write_bytes(tmp_path / "x.bin", object())  # type: ignore[arg-type]
    assert list(tmp_path.iterdir()) == []


def test_a_posed_capture_folder_gets_the_umask_not_mkdtemp_0700(tmp_path, umask):
    import numpy as np

    from gautoao_core.capture import read_capture, write_posed_capture
    from gautoao_core.reconstruct.synthetic import write_synthetic_capture

    src = read_capture(write_synthetic_capture(tmp_path / "src", 2, 16, 12))
    umask(0o022)
    dst = write_posed_capture(src, np.stack([f.T_E_C for f in src.frames]), np.ones(2, bool), tmp_path / "dst",
                              {"estimator": "test"})
    assert stat.S_IMODE(dst.stat().st_mode) == 0o755
    assert stat.S_IMODE((dst / "transforms.json").stat().st_mode) == 0o644
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # the hidden folder was renamed
