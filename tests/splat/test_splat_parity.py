"""cpu vs torch-ref on randomised hard scenes: forward max abs error <= 1e-4 and gradient
relative error <= 1e-3 for every parameter (and means2d)."""

from __future__ import annotations

import pytest
from _splat_cases import PARAMS, hard_scene, rel_err, render_and_grads

from gautoao_core.registry import load_registry

SEEDS = list(range(24))


@pytest.fixture(scope="module")
def splatters():
    reg = load_registry()
    return reg.create("splatter", "torch-ref"), reg.create("splatter", "cpu")


@pytest.mark.parametrize("seed", SEEDS)
def test_cpu_matches_torch_ref(splatters, seed):
    ref, cpu = splatters
    d = (1, 4, 32)[seed % 3]
    sc = hard_scene(seed, d)
    out_r, g_r, meta_r = render_and_grads(ref, sc)
    out_c, g_c, meta_c = render_and_grads(cpu, sc)
    # The scene really exercises the cases: something is culled, something visible.
    vis = meta_r["visible"]
    assert vis.any() and (~vis).any()
    assert (meta_r["radii"] == meta_c["radii"]).all()
    for k in ("colors", "depths", "alphas"):
        err = float((out_c[k] - out_r[k]).abs().max())
        assert err <= 1e-4, f"seed {seed} D={d}: forward {k} max abs error {err:.2e}"
    for k in PARAMS + ("means2d",):
        assert float(g_r[k].abs().max()) > 0, f"{k} got no gradient at all"
        e = rel_err(g_c[k], g_r[k])
        assert e <= 1e-3, f"seed {seed} D={d}: grad {k} relative error {e:.2e}"


def test_large_channel_count_colour_gradient(splatters):
    """D = 64 (feature lifting): colours' gradient is the blending-weighted feature sum."""
    ref, cpu = splatters
    sc = hard_scene(99, 64)
    _, g_r, _ = render_and_grads(ref, sc)
    _, g_c, _ = render_and_grads(cpu, sc)
    assert rel_err(g_c["colors"], g_r["colors"]) <= 1e-4


@pytest.mark.parametrize("seed", range(8))
def test_depth_order_is_a_stable_sort(seed):
    """The cpu splatter's integer-key depth order equals torch's stable sort, ties, zeros, negative
    and infinite depths included."""
    import numpy as np
    import torch

    from gautoao_core.splat.cpu import depth_order

    rng = np.random.default_rng(seed)
    c, n = int(rng.integers(1, 4)), int(rng.integers(20, 4000))
    d = (rng.normal(size=(c, n)) * (1e-3, 1.0, 1e6)[seed % 3]).astype(np.float32)
    d[:, rng.integers(0, n, size=n // 3)] = d[0, 0]  # many ties
    d[:, ::7] = 0.0
    d[0, 3], d[0, 4] = np.inf, -np.inf
    t = torch.from_numpy(d)
    expected = torch.sort(t, dim=1, stable=True).indices.numpy()
    got = depth_order(t)
    assert got.dtype == np.int64 and got.shape == (c, n)
    assert (got == expected).all()
