"""Differentiable Gaussian splatting on the CPU, shared by the ``splatter`` plugins.

Modules (torch and numba are imported lazily, never by ``import gautoao_core``):

* :mod:`.projection` - EWA projection in plain torch (gsplat 1.5 conventions, ``eps2d`` low-pass,
  opacity-aware radii), so ``means2d`` is a real graph intermediate; :func:`~.projection.antialias`
  is gsplat's "antialiased" opacity scale.
* :mod:`.reference` - ``torch-ref`` tile rasteriser differentiated by autograd (the oracle).
* :mod:`.cpu` / :mod:`._numba_kernels` - the fast ``cpu`` rasteriser with an analytic backward.
* :mod:`.render` - :func:`rasterize`, the functional core returning a ``RasterOutput``.
* :mod:`.strategy` - clone / split / prune densification usable with every backend.
* :mod:`.scenes` - random scenes and cameras for tests and benchmarks.
* :mod:`.benchmark` - the ``gautoao bench splat`` measurements.

Most users go through the registry: ``load_registry().create("splatter", "cpu").rasterize(...)``.
"""

from __future__ import annotations

__all__ = ["rasterize"]


def rasterize(*args, **kwargs):
    """See :func:`gautoao_core.splat.render.rasterize` (imported lazily)."""
    from .render import rasterize as _r

    return _r(*args, **kwargs)
