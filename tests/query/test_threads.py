"""query.threads: an answer runs on that many threads in torch, numba and OpenBLAS, and every setting
comes back afterwards (also after an error)."""

import numba
import pytest
import torch
from threadpoolctl import threadpool_info, threadpool_limits

import gautoao_core.api as api
from gautoao_core.benchmarks.query import synthetic_api_scene
from gautoao_core.query.threads import query_threads


def _counts() -> tuple[int, int, int]:
    blas = [p["num_threads"] for p in threadpool_info() if p["internal_api"] == "openblas"]
    assert blas, "numpy's OpenBLAS is not among the loaded thread pools"
    return torch.get_num_threads(), numba.get_num_threads(), min(blas)


@pytest.fixture
def two_threads():
    """Every pool at two threads (as on a 2-core machine without OMP_NUM_THREADS), restored after."""
    old_torch, old_numba = torch.get_num_threads(), numba.get_num_threads()
    torch.set_num_threads(2)
    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    with threadpool_limits(limits=2):
        yield _counts()
    torch.set_num_threads(old_torch)
    numba.set_num_threads(old_numba)


def test_limits_and_restores(two_threads):
    assert two_threads[0] == 2 and two_threads[2] == 2
    with query_threads(1):
        assert _counts() == (1, 1, 1)
    assert _counts() == two_threads
    with pytest.raises(RuntimeError), query_threads(1):
        raise RuntimeError("boom")
    assert _counts() == two_threads
    with query_threads(0):
        assert _counts() == two_threads


@pytest.mark.parametrize("threads", [1, 0])
def test_answer_runs_on_query_threads(two_threads, monkeypatch, threads):
    scene, _ = synthetic_api_scene(3000)
    scene.config.query.threads = threads
    seen = []
    original = api.run_query

    def recording(*args, **kwargs):
        seen.append(_counts())
        return original(*args, **kwargs)

    monkeypatch.setattr(api, "run_query", recording)
    ans = scene.answer("a knife", "cut bread")
    assert ans.part == "blade" and len(ans.indices) > 0
    assert seen == [(1, 1, 1) if threads == 1 else two_threads]
    assert _counts() == two_threads
