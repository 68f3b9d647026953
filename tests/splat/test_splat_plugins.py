"""The splatter plugins through the real registry: names, options, availability, shape errors."""

from __future__ import annotations

import importlib.util
import sys

import gautoao_plugins.splatters as splatters
import pytest
import torch

from gautoao_core.cli import main
from gautoao_core.errors import PluginError, ShapeError
from gautoao_core.interfaces import RasterOutput, Splatter
from gautoao_core.registry import Registry, load_registry
from gautoao_core.splat.scenes import random_scene, ring_cameras


@pytest.fixture
def reg():
    r = Registry()
    r.register_plugin(splatters, distribution="gautoao")
    return r


def test_three_backends_registered(reg):
    assert reg.names("splatter") == ["cpu", "gsplat", "torch-ref"]
    for name in ("cpu", "torch-ref"):
        s = reg.create("splatter", name)
        assert isinstance(s, Splatter) and s.device == "cpu"
    assert "gsplat" in load_registry().names("splatter")


def test_options_are_validated(reg):
    assert reg.create("splatter", "cpu", {"threads": 1}).options.threads == 1
    with pytest.raises(Exception, match="threads"):
        reg.create("splatter", "cpu", {"threads": -1})
    with pytest.raises(Exception, match="tile_sise"):
        reg.create("splatter", "torch-ref", {"tile_sise": 8})


def test_gsplat_unusable_here_with_reason_and_no_import(reg, monkeypatch):
    ok, reason = reg.get("splatter", "gsplat").availability()
    if importlib.util.find_spec("gsplat") is None:
        assert not ok and "gsplat not installed" in reason
    # Pretend gsplat is installed but there is no GPU: the check must say so without importing it.
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: object() if name == "gsplat" else real(name, *a))
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    monkeypatch.delitem(sys.modules, "gsplat", raising=False)
    ok, reason = reg.get("splatter", "gsplat").availability()
    assert not ok and reason.startswith("no CUDA device")
    assert "gsplat" not in sys.modules
    with pytest.raises(PluginError, match="not usable here: no CUDA device"):
        reg.create("splatter", "gsplat")


def test_gsplat_import_failure_is_reported(reg, monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: object() if name == "gsplat" else real(name, *a))
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setitem(sys.modules, "gsplat", None)  # makes `import gsplat` raise ImportError
    ok, reason = reg.get("splatter", "gsplat").availability()
    assert not ok and reason.startswith("gsplat import failed")


def test_plugins_listing_does_not_crash(capsys):
    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    assert "torch-ref" in out and "gsplat" in out


@pytest.mark.parametrize("name", ["cpu", "torch-ref"])
def test_shape_errors_name_the_layout(reg, name):
    s = reg.create("splatter", name)
    sc = random_scene(10, 3)
    V, K = ring_cameras(1, 16, 16)
    with pytest.raises(ShapeError, match="quats: expected shape 10x4"):
        s.rasterize(sc["means"], sc["quats"][:, :3], sc["scales"], sc["opacities"], sc["colors"], V, K, 16, 16)
    with pytest.raises(ShapeError, match="Ks: expected shape 1x3x3"):
        s.rasterize(sc["means"], sc["quats"], sc["scales"], sc["opacities"], sc["colors"], V, K[0], 16, 16)
    with pytest.raises(ShapeError, match="backgrounds"):
        s.rasterize(sc["means"], sc["quats"], sc["scales"], sc["opacities"], sc["colors"], V, K, 16, 16,
                    backgrounds=torch.zeros(1, 4))


def test_rasterize_returns_raster_output(reg):
    s = reg.create("splatter", "cpu", {"threads": 1})
    sc = random_scene(300, 5)
    V, K = ring_cameras(3, 24, 20)
    out = s.rasterize(sc["means"], sc["quats"], sc["scales"], sc["opacities"], sc["colors"], V, K, 24, 20)
    assert isinstance(out, RasterOutput)
    assert out.colors.shape == (3, 20, 24, 5) and out.depths.shape == (3, 20, 24, 1) and out.alphas.shape == (3, 20, 24, 1)
    assert out.alphas.max() > 0.3


def test_the_functional_core_defaults_to_the_plugins_rasteriser(reg):
    """splat.render.rasterize with its defaults renders what every splatter plugin does with its own
    (antialiased, eps2d 0.1), not the classic 0.3 low-pass."""
    from gautoao_core.splat.render import rasterize

    sc = random_scene(300, 3, seed=2)
    V, K = ring_cameras(2, 24, 20)
    args = (sc["means"], sc["quats"], sc["scales"], sc["opacities"], sc["colors"], V, K, 24, 20)
    core = rasterize(*args, near_plane=0.01, far_plane=100.0, backend="cpu")
    for name in ("cpu", "torch-ref"):
        plugin = reg.create("splatter", name).rasterize(*args, near_plane=0.01, far_plane=100.0)
        torch.testing.assert_close(core.colors, plugin.colors, rtol=1e-4, atol=1e-4)
    classic = rasterize(*args, near_plane=0.01, far_plane=100.0, backend="cpu", rasterize_mode="classic", eps2d=0.3)
    assert float((classic.colors - core.colors).abs().max()) > 1e-3


def test_weighted_sums_of_cpu_and_torch_ref_agree(reg):
    """The cpu splatter's one-pass weighted sums equal torch-ref's (the interface's default, from
    autograd, in chunks); a channel of ones gives the blending weights, which sum to the total alpha."""
    cpu, ref = reg.create("splatter", "cpu"), reg.create("splatter", "torch-ref")
    sc = random_scene(200, 3, seed=4)
    V, K = ring_cameras(2, 20, 20)
    F = torch.rand(2, 20, 20, 70, generator=torch.Generator().manual_seed(0))
    F = torch.cat([F, torch.ones(2, 20, 20, 1)], dim=-1)
    args = (sc["means"], sc["quats"], sc["scales"], sc["opacities"], F, V, K, 20, 20)
    s_cpu = cpu.weighted_sums(*args)  # the cpu splatter's own one-pass kernel
    ref.weighted_sums_chunk = 16  # the interface's default, render + backward per 16 channels (5 chunks)
    s_ref = ref.weighted_sums(*args)
    assert s_cpu.shape == s_ref.shape == (200, 71)
    torch.testing.assert_close(s_cpu, s_ref, rtol=1e-4, atol=1e-5)
    out = ref.rasterize(sc["means"], sc["quats"], sc["scales"], sc["opacities"], torch.ones(200, 1), V, K, 20, 20)
    w = s_ref[:, -1]
    assert abs(float(w.sum()) - float(out.alphas.sum())) < 1e-3 * float(out.alphas.sum())


def test_numba_cache_fallback_when_no_cache_location(monkeypatch):
    """When numba finds no writable cache location, the kernels compile without caching."""
    from gautoao_core.splat import _numba_kernels as k

    calls = []

    def fake_njit(cache=False, **kw):
        calls.append(cache)
        if cache:
            raise RuntimeError("cannot cache function 'f': no locator available for file 'x'")
        return lambda fn: fn

    monkeypatch.setattr(k, "njit", fake_njit)

    @k._jit()
    def f(x):
        return x + 1

    assert f(1) == 2 and calls == [True, False]


def test_threads_option_forward_and_backward():
    import numba

    s = load_registry().create("splatter", "cpu", {"threads": 1})
    sc = {k: v.requires_grad_(True) for k, v in random_scene(300, 3).items()}
    V, K = ring_cameras(1, 24, 24)
    before = numba.get_num_threads()
    out = s.rasterize(sc["means"], sc["quats"], sc["scales"], sc["opacities"], sc["colors"], V, K, 24, 24)
    out.colors.sum().backward()
    assert numba.get_num_threads() == before and sc["means"].grad.abs().sum() > 0
