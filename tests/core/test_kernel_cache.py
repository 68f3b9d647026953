"""The numba kernel cache lives outside the package (gautoao_core.kernel_cache)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from gautoao_core import kernel_cache

# A small cached kernel of the package, run in a fresh process; prints where numba caches and how
# many compilations the call needed (0 = loaded from the cache).
_PROBE = """
import json, numpy as np
import gautoao_core, numba
from gautoao_core.kernel_cache import CompileRecorder
with CompileRecorder() as rec:
    from gautoao_core.query._graph_kernels import masked_bfs
    r = masked_bfs(np.array([0, 1, 2, 3]), np.array([1, 0, 2]), np.ones(3, np.bool_), 0)
print(json.dumps({"dir": numba.config.CACHE_DIR, "compiled": len(rec.records), "reached": r.tolist()}))
"""


def _probe(env: dict[str, str]) -> dict:
    base = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    out = subprocess.run([sys.executable, "-c", _PROBE], env={**base, **env}, capture_output=True, text=True,
                         timeout=600, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_kernels_cache_under_the_user_cache_dir_and_load_from_it(tmp_path):
    env = {"XDG_CACHE_HOME": str(tmp_path)}
    first = _probe(env)
    root = tmp_path / "gautoao" / "numba"
    assert first["dir"] == str(root)
    assert first["reached"] == [True, True, False]
    assert first["compiled"] >= 1
    assert list(root.rglob("*.nbi")) and list(root.rglob("*.nbc"))  # index + compiled code
    second = _probe(env)
    assert second["compiled"] == 0 and second["reached"] == first["reached"]


def test_an_unwritable_cache_dir_still_runs_the_kernels(tmp_path):
    blocker = tmp_path / "not-a-dir"
    blocker.write_text("a file where the cache folder would go")
    res = _probe({"XDG_CACHE_HOME": str(blocker)})
    assert res["reached"] == [True, True, False]


def test_numba_cache_dir_set_by_the_user_wins(monkeypatch, tmp_path):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))
    assert kernel_cache.configure() == tmp_path / "mine"
    assert os.environ["NUMBA_CACHE_DIR"] == str(tmp_path / "mine")


def test_configure_updates_an_imported_numba(monkeypatch, tmp_path):
    import numba

    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(numba.config, "CACHE_DIR", numba.config.CACHE_DIR)
    path = kernel_cache.configure()
    assert path == Path(tmp_path) / "gautoao" / "numba"
    assert numba.config.CACHE_DIR == str(path) == os.environ["NUMBA_CACHE_DIR"]
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    assert kernel_cache.cache_dir() == Path.home() / ".cache" / "gautoao" / "numba"
