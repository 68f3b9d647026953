"""The thread count a query runs on, set for its duration and restored after.

A query is a string of small steps (matrix products over 100k x ~30 features, a 64 px render,
graph walks): too small for a second thread to pay for its wake-up, and on a shared machine the
threads of OpenBLAS, torch and numba spin-wait for a busy core. One thread was both faster and
cheaper on 2 cores (docs/results.md, Queries), so that is the default of ``query.threads``.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from ..threadpools import pools


@contextmanager
def query_threads(n: int) -> Iterator[None]:
    """Run the block with at most ``n`` threads in torch (intra-op), numba (parallel kernels) and
    the BLAS / OpenMP pools; 0 leaves every setting as it is. The previous settings come back on
    exit. torch's count is process-wide: a query on another thread meanwhile runs with it too."""
    if n <= 0:
        yield
        return
    import numba
    import torch

    old_torch, old_numba = torch.get_num_threads(), numba.get_num_threads()
    torch.set_num_threads(min(n, old_torch))
    numba.set_num_threads(min(n, old_numba))  # numba's count is per calling thread
    try:
        with pools().limit(limits=n):
            yield
    finally:
        torch.set_num_threads(old_torch)
        numba.set_num_threads(old_numba)
