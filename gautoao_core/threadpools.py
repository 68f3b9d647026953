"""The native thread pools of the loaded libraries (numpy's BLAS, the OpenMP runtimes), through threadpoolctl.

Used to run a stage's small products on fewer threads than the library's default of one per core:
OpenBLAS's idle threads spin for a while before they sleep, so on a shared machine a second thread
on a small product costs far more than it saves (``preprocess.blas_threads``, ``query.threads``).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

_controller: Any = None


def pools() -> Any:
    """threadpoolctl's controller of the BLAS and OpenMP pools loaded so far, found once: call it after
    torch and numba are imported, so that their OpenMP runtimes are among them."""
    global _controller
    if _controller is None:
        from threadpoolctl import ThreadpoolController

        _controller = ThreadpoolController()
    return _controller


@contextmanager
def blas_threads(n: int) -> Iterator[None]:
    """Run the block with at most ``n`` threads in the BLAS libraries (numpy's OpenBLAS; torch's own
    BLAS follows ``torch.set_num_threads``, untouched); 0 leaves them as they are. Restored on exit."""
    if n <= 0:
        yield
        return
    with pools().limit(limits=n, user_api="blas"):
        yield
