"""The query stage's kNN graph cache: a damaged file is rebuilt with a one-line note, never a traceback."""

from __future__ import annotations

import numpy as np
import pytest
from log_capture import log_lines

from gautoao_core.query.engine import QueryScene
from gautoao_core.query.graph import knn_graph
from gautoao_core.query.stage import GRAPH_FILE, cached_graph


def _scene(n=60, seed=0):
    rng = np.random.default_rng(seed)
    means = rng.uniform(-0.02, 0.02, (n, 3)).astype(np.float32)
    return QueryScene(means=means, quats=np.tile([1, 0, 0, 0], (n, 1)).astype(np.float32),
                      scales=np.full((n, 3), 0.002, np.float32), opacities=np.full(n, 0.9, np.float32),
                      rgb=np.full((n, 3), 0.5, np.float32), clip={}, dino=np.zeros((n, 4), np.float32))


def _same(a, b):
    return a.shape == b.shape and (a != b).nnz == 0


def test_a_good_graph_cache_is_reused_without_a_note(tmp_path):
    with log_lines() as logs:
        cached_graph(_scene(), tmp_path, 4, 0.01)
    assert (tmp_path / GRAPH_FILE).is_file() and logs == []
    before = (tmp_path / GRAPH_FILE).stat().st_mtime_ns
    s = _scene()
    with log_lines() as logs:
        cached_graph(s, tmp_path, 4, 0.01)
    assert logs == [] and (tmp_path / GRAPH_FILE).stat().st_mtime_ns == before
    assert _same(s.graphs[(4, 0.01)], knn_graph(s.means, 4, 0.01))


@pytest.mark.parametrize("damage", ["truncated", "garbage", "empty", "pickle", "wrong-shape", "bad-indices"])
def test_a_damaged_graph_cache_is_rebuilt_with_a_note(tmp_path, damage):
    import io

    import scipy.sparse as sps

    cached_graph(_scene(), tmp_path, 4, 0.01)
    path = tmp_path / GRAPH_FILE
    good = path.read_bytes()
    if damage == "truncated":
        path.write_bytes(good[: len(good) // 2])
    elif damage == "garbage":
        path.write_bytes(b"\x00 not a zip \xff" * 40)
    elif damage == "empty":
        path.write_bytes(b"")
    elif damage == "pickle":
        import pickle

        path.write_bytes(pickle.dumps({"x": 1}))
    else:
        g = sps.random(60, 60, density=0.05, format="csr", random_state=0) if damage == "bad-indices" else sps.eye(10, format="csr")
        if damage == "bad-indices":
            g.indices[0] = 999  # points past the last Gaussian
        buf = io.BytesIO()
        sps.save_npz(buf, g)
        path.write_bytes(buf.getvalue())
    s = _scene()
    with log_lines() as logs:
        cached_graph(s, tmp_path, 4, 0.01)
    assert len(logs) == 1 and str(path) in logs[0] and "rebuilding it" in logs[0]
    assert _same(s.graphs[(4, 0.01)], knn_graph(s.means, 4, 0.01))
    assert path.read_bytes() == good  # rewritten: the next query reads it again
