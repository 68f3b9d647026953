"""The cpu splatter's one-pass weighted sums (learning-free lifting) and the exp skip of its kernels."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from gautoao_core.errors import ShapeError
from gautoao_core.registry import load_registry
from gautoao_core.splat import cpu
from gautoao_core.splat.projection import ALPHA_THRESHOLD
from gautoao_core.splat.scenes import random_scene, ring_cameras


def _args(n=250, views=2, size=24, channels=40, seed=3):
    sc = random_scene(n, 3, seed=seed)
    V, K = ring_cameras(views, size, size)
    F = torch.rand(views, size, size, channels, generator=torch.Generator().manual_seed(seed))
    return (sc["means"], sc["quats"], sc["scales"], sc["opacities"], F, V, K, size, size)


def test_weighted_sums_do_not_depend_on_threads_or_channel_chunks(monkeypatch):
    reg = load_registry()
    args = _args()
    one = reg.create("splatter", "cpu", {"threads": 1}).weighted_sums(*args)
    two = reg.create("splatter", "cpu", {"threads": 2}).weighted_sums(*args)
    assert float(one.abs().sum()) > 0
    assert torch.equal(one, two)
    # a pair buffer too small for all 40 channels: several passes, the same sums
    monkeypatch.setattr(cpu, "PAIR_BUFFER_BYTES", 4 * 7 * 4000)
    chunked = reg.create("splatter", "cpu", {"threads": 2}).weighted_sums(*args)
    assert torch.equal(one, chunked)


def test_weighted_sums_are_the_colour_gradient_of_a_render():
    """The sums are what the interface's default computes: d sum(render * F) / d colors."""
    s = load_registry().create("splatter", "cpu")
    means, quats, scales, opac, F, V, K, W, H = _args(channels=5)
    colors = torch.zeros(means.shape[0], 5, requires_grad=True)
    out = s.rasterize(means, quats, scales, opac, colors, V, K, W, H)
    (g,) = torch.autograd.grad((out.colors * F).sum(), colors)
    torch.testing.assert_close(s.weighted_sums(means, quats, scales, opac, F, V, K, W, H), g, rtol=1e-5, atol=1e-6)


def test_weighted_sums_refuse_targets_of_the_wrong_size():
    s = load_registry().create("splatter", "cpu")
    means, quats, scales, opac, F, V, K, W, H = _args()
    with pytest.raises(ShapeError, match=r"\(C, H, W, F\)"):
        s.weighted_sums(means, quats, scales, opac, F[:, :-1], V, K, W, H)
    with pytest.raises(ShapeError, match="quats"):
        s.weighted_sums(means, quats[:-1], scales, opac, F, V, K, W, H)
    ref = load_registry().create("splatter", "torch-ref")  # the interface's default refuses them too
    with pytest.raises(ShapeError, match=r"\(C, H, W, F\)"):
        ref.weighted_sums(means, quats, scales, opac, F[..., 0], V, K, W, H)


@pytest.mark.parametrize("above", [True, False])
def test_a_pixel_just_above_the_alpha_threshold_is_still_blended(above):
    """The kernels skip the exp beyond a conservative sigma; a pixel whose alpha passes 1/255 by a
    hair must still be blended, one that misses it by a hair must not."""
    from gautoao_core.splat import _numba_kernels as k

    o = 0.5
    s_edge = math.log(o / ALPHA_THRESHOLD)
    sigma = s_edge * (1 - 2e-6) if above else s_edge * (1 + 2e-6)
    d = math.sqrt(2 * sigma)  # isotropic conic 1: sigma = d^2 / 2 at pixel (0, 0)
    f = np.float32
    means2d = np.array([[[0.5 + d, 0.5]]], f)
    conics = np.array([[[1.0, 0.0, 1.0]]], f)
    opac = np.array([[o]], f)
    radii = np.array([[[8, 8]]], np.int32)
    offsets, ids = k.bin_tiles(np.array([[[0, 0, 1, 1]]], np.int32), np.zeros((1, 1), np.int64), 1, 1)
    oc, od = np.zeros((1, 16, 16, 1), f), np.zeros((1, 16, 16), f)
    ot, ol = np.ones((1, 16, 16), f), np.zeros((1, 16, 16), np.int32)
    k.raster_fwd(means2d, conics, opac, np.ones((1, 1), f), np.ones((1, 1), f), radii, offsets, ids, 16, 16, 1, 1,
                 oc, od, ot, ol)
    pairs = np.zeros((1, 1), f)
    k.raster_weighted_sums(means2d, conics, opac, radii, offsets, ids, 16, 16, 1, 1, np.ones((1, 16, 16, 1), f), pairs)
    alpha = 1.0 - float(ot[0, 0, 0])
    if above:
        assert alpha == pytest.approx(ALPHA_THRESHOLD, rel=1e-4)
    else:
        assert alpha == 0.0
    # the one-pass lifting kernel blends exactly the same pixels with the same weights
    assert float(pairs.sum()) == pytest.approx(float((1.0 - ot).sum()), rel=1e-6, abs=1e-12)
