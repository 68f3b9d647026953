"""How OpenMP's worker threads wait between parallel loops: passively, unless the user says otherwise.

numba's kernels (its OpenMP threading layer) and torch's CPU ops run their parallel loops on GNU
OpenMP thread pools. By default a worker spins for a while after each loop before it sleeps. With any
other process on the cores (a camera driver, ROS nodes, a second run) the spinning workers take the
CPU that the working threads need, and every loop waits for its slowest thread: at load 5-8 on two
cores the demo's fit ran 4-5x as long as with passive waiting (docs/results.md, End to end).
``OMP_WAIT_POLICY=PASSIVE`` makes idle workers sleep at once, for the cost of a thread wake-up per
loop. Importing :mod:`gautoao_core` sets it unless the environment already has a value (the user's
wins). OpenMP reads it when its runtime loads, i.e. when torch or numba's parallel kernels load: it
takes effect when :mod:`gautoao_core` is imported first (the ``gautoao`` command always does), and it
is inherited by worker processes (``gautoao kernels``, Ray).
"""

from __future__ import annotations

import os

ENV = "OMP_WAIT_POLICY"
DEFAULT = "PASSIVE"


def configure() -> str:
    """Set ``OMP_WAIT_POLICY`` to :data:`DEFAULT` unless it is set; return the value in force."""
    return os.environ.setdefault(ENV, DEFAULT)
