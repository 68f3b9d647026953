"""Importing gautoao_core makes OpenMP's idle workers sleep (OMP_WAIT_POLICY=PASSIVE) unless the user
chose otherwise, and both OpenMP runtimes a run loads (torch's and numba's) read it."""

from __future__ import annotations

import os
import re
import subprocess
import sys

PROBE = """
import gautoao_core, os, torch
import gautoao_core.splat._numba_kernels  # sets numba's threading-layer order
from numba.np.ufunc import parallel
parallel._launch_threads()
import numba
print("policy", os.environ.get("OMP_WAIT_POLICY"), "layer", numba.threading_layer())
"""


def _probe(**env: str) -> tuple[str, list[str]]:
    base = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    run = subprocess.run([sys.executable, "-c", PROBE], env={**base, "OMP_DISPLAY_ENV": "VERBOSE", **env},
                         capture_output=True, text=True, timeout=300, check=True)
    return run.stdout, re.findall(r"GOMP_SPINCOUNT = '(\d+)'", run.stderr)


def test_idle_workers_sleep_in_every_openmp_runtime():
    out, spins = _probe()
    assert "policy PASSIVE layer omp" in out
    assert len(spins) == 2, "torch's and numba's OpenMP runtimes should both have loaded"
    assert spins == ["0", "0"]  # passive: no spinning before a worker sleeps


def test_the_users_choice_wins():
    out, spins = _probe(OMP_WAIT_POLICY="ACTIVE")
    assert "policy ACTIVE" in out
    assert spins and all(int(s) > 0 for s in spins)
