"""Built-in splatter plugins: ``torch-ref``, ``cpu`` and ``gsplat`` (kind ``splatter``).

All three implement :class:`gautoao_core.interfaces.Splatter` (:mod:`.cpu`, :mod:`.cuda`) (modelled on
``gsplat.rasterization``) and return a :class:`~gautoao_core.interfaces.RasterOutput`:

* ``torch-ref`` - plain PyTorch tile rasteriser, differentiated by autograd. Slow, obviously
  correct: the oracle the other backends are tested against.
* ``cpu`` - numba projection and tile rasteriser, both with analytic backward passes; computes in
  float32 (projection in float64). Much faster than torch-ref (``gautoao bench splat`` measures
  it). First use compiles the kernels (about 10-20 s on 2 cores, cached on disk afterwards; see
  :mod:`gautoao_core.splat._numba_kernels`). No gradient reaches viewmats or Ks.
* ``gsplat`` - wraps ``gsplat.rasterization`` on a CUDA GPU (``pip install 'gautoao[cuda]'``);
  reports itself unusable, with the reason, when there is no GPU or gsplat is missing.

Usage::

    from gautoao_core.registry import load_registry
    splatter = load_registry().create("splatter", "cpu")        # or {"threads": 2}
    out = splatter.rasterize(means, quats, scales, opacities, colors, viewmats, Ks, W, H,
                             near_plane=0.01, far_plane=100.0, backgrounds=None)
    out.colors   # (C, H, W, D)   out.depths (C, H, W, 1)   out.alphas (C, H, W, 1)
    out.meta["means2d"].retain_grad()   # before backward, for densification
    # densify with gautoao_core.splat.strategy.DensifyStrategy (works with every backend)

Every backend rasterises in gsplat's "antialiased" mode by default (``rasterize_mode``, ``eps2d``
0.1 px^2: each opacity scaled so the low-pass keeps the Gaussian's mass; see
:func:`gautoao_core.splat.projection.antialias`); ``{"rasterize_mode": "classic", "eps2d": 0.3}`` is
the original 3DGS rasteriser.

Arguments: means (N,3) world; quats (N,4) wxyz (any norm); scales (N,3) linear; opacities (N,)
in [0,1]; colors (N,D), any D (64 and more is fine); viewmats (C,4,4) world-to-camera (OpenCV);
Ks (C,3,3). Gradients reach means, quats, scales, opacities and colors.

Learning-free feature lifting: :meth:`~gautoao_core.interfaces.Splatter.weighted_sums` gives, per
Gaussian, ``sum_p w_gp F(p)``, the blending-weight-weighted sum of 2D features F (C,H,W,D) over
the pixels it touches (with F = 1, the weight sum). The interface's default gets it from any
backend as the gradient of ``sum(render * F)`` w.r.t. ``colors`` (one render and its backward per
512 channels); the ``cpu`` backend overrides it with one forward pass that adds ``w * F(p)`` where
it blends (the same pixels and weights), deterministic for any thread count. The reconstruct
stage's lifting (:func:`gautoao_core.reconstruct.lift.lift_learning_free`) calls it once per view.
"""

from __future__ import annotations

import importlib.util
from typing import Literal

from pydantic import Field

from gautoao_core.hookspec import hookimpl
from gautoao_core.registry import ComponentSpec, PluginOptions, lazy
from gautoao_core.splat.render import RASTER_EPS2D, RASTER_MODE


class _CommonOptions(PluginOptions):
    eps2d: float = Field(RASTER_EPS2D, ge=0.0, description=(
        "Low-pass added to the 2D covariance diagonal, px^2 (0.1 with 'antialiased': Mip-Splatting's 2D "
        "filter, about a one-pixel box; gsplat's own default is 0.3 classic)."))
    rasterize_mode: Literal["classic", "antialiased"] = Field(RASTER_MODE, description=(
        "'antialiased' scales each opacity by sqrt(det(S) / det(S + eps2d I)), so the low-pass spreads a "
        "Gaussian's mass (Mip-Splatting); 'classic' adds eps2d without that (the original 3DGS)."))


class TorchRefOptions(_CommonOptions):
    tile_size: int = Field(16, ge=1, le=256, description="pixel tile edge used to build the per-tile Gaussian lists")


class CpuOptions(_CommonOptions):
    threads: int = Field(0, ge=0, description="numba worker threads; 0 = numba's default (all cores)")


class GsplatOptions(_CommonOptions):
    tile_size: int = Field(16, ge=1, le=256, description="gsplat tile size in pixels")
    packed: bool = Field(False, description="gsplat packed mode (less memory for large scenes)")


def _cpu_check() -> str | None:
    if importlib.util.find_spec("numba") is None:
        return "numba is not installed; run: pip install numba"
    return None


def gsplat_check() -> str | None:
    """Why gsplat is unusable here, or None. Never imports gsplat without a CUDA device (on a
    machine with nvcc but no GPU, gsplat would try to JIT-compile its kernels)."""
    if importlib.util.find_spec("gsplat") is None:
        return "gsplat not installed; run: pip install 'gautoao[cuda]'"
    try:
        import torch
    except Exception as exc:  # pragma: no cover - torch is a core dependency
        return f"torch import failed: {exc}"
    if not torch.cuda.is_available():
        return "no CUDA device (torch.cuda.is_available() is False)"
    try:
        import gsplat  # noqa: F401
    except Exception as exc:
        return f"gsplat import failed: {type(exc).__name__}: {exc}"
    return None


@hookimpl
def gautoao_components():
    return [
        ComponentSpec(kind="splatter", name="torch-ref", options=TorchRefOptions,
                      factory=lazy("gautoao_plugins.splatters.cpu:TorchRefSplatter"), check=None,
                      summary="plain PyTorch tile rasteriser (autograd), the test oracle; slow"),
        ComponentSpec(kind="splatter", name="cpu", options=CpuOptions,
                      factory=lazy("gautoao_plugins.splatters.cpu:CpuSplatter"), check=_cpu_check,
                      summary="numba tile rasteriser with analytic backward (fast on CPU)"),
        ComponentSpec(kind="splatter", name="gsplat", options=GsplatOptions, factory=lazy("gautoao_plugins.splatters.cuda:GsplatSplatter"),
                      check=gsplat_check, summary="gsplat.rasterization on a CUDA GPU"),
    ]
