"""`gautoao kernels` compiles every kernel a run needs into the cache, with the signatures the run uses."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from gautoao_core.cli import main
from gautoao_core.kernel_build import GROUPS


def _gautoao(args: list[str], cache, timeout: int = 1500) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    env["NUMBA_CACHE_DIR"] = str(cache)
    out = subprocess.run([sys.executable, "-m", "gautoao_core.cli", "-q", *args], env=env, capture_output=True,
                         text=True, timeout=timeout)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


@pytest.mark.slow
def test_after_kernels_a_run_compiles_nothing(tmp_path):
    cache = tmp_path / "numba"
    built = _gautoao(["kernels", "--jobs", "2", "--json"], cache)
    assert built["cache_dir"] == str(cache) and built["jobs"] == 2
    assert [g["group"] for g in built["groups"]] == list(GROUPS)
    assert all(g["compiled"] >= 1 for g in built["groups"]), built  # an empty cache: every group compiles
    assert list(cache.rglob("*.nbi"))
    again = _gautoao(["kernels", "--json"], cache)
    assert again["compiled"] == 0  # cached: nothing to do
    # a real (tiny) demo run on that cache: the fit, lifting and query load every kernel from it
    run = _gautoao(["bench", "e2e", "--frames", "4", "--size", "80x60", "-o", "reconstruct.iterations=3",
                    "--json", str(tmp_path / "e2e.json"), "--out", str(tmp_path / "run")], cache)
    assert run["kernels"]["compiled"] == 0, run["kernels"]


def test_jobs_below_one_is_refused(capsys):
    assert main(["kernels", "--jobs", "0"]) == 2
    assert "--jobs must be at least 1" in capsys.readouterr().err
