"""The ``torch-ref`` and ``cpu`` backends: :func:`gautoao_core.splat.render.rasterize` with the
``torch-ref`` (plain PyTorch, autograd) or ``cpu`` (numba kernels, analytic backward) rasteriser."""

from __future__ import annotations

import contextlib

from gautoao_core.interfaces import Splatter


class TorchRefSplatter(Splatter):
    """Plain PyTorch tile rasteriser, differentiated by autograd: the oracle of the other backends."""

    device = "cpu"
    backend = "torch-ref"

    def __init__(self, options) -> None:
        self.options = options

    @contextlib.contextmanager
    def _threads(self):
        threads = getattr(self.options, "threads", 0)
        if not threads:
            yield
            return
        import numba

        # sets numba's threading-layer order; it must run before get_num_threads starts a layer
        import gautoao_core.splat._numba_kernels  # noqa: F401

        old = numba.get_num_threads()
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        try:
            yield
        finally:
            numba.set_num_threads(old)

    def rasterize(self, means, quats, scales, opacities, colors, viewmats, Ks, width, height, *,
                  near_plane=0.01, far_plane=1e10, backgrounds=None):
        from gautoao_core.splat.render import rasterize

        with self._threads():
            return rasterize(means, quats, scales, opacities, colors, viewmats, Ks, width, height,
                             near_plane=near_plane, far_plane=far_plane, backgrounds=backgrounds,
                             backend=self.backend, eps2d=self.options.eps2d,
                             tile_size=getattr(self.options, "tile_size", 16),
                             rasterize_mode=self.options.rasterize_mode)


class CpuSplatter(TorchRefSplatter):
    """Numba projection and tile rasteriser with analytic backward passes."""

    backend = "cpu"

    def weighted_sums(self, means, quats, scales, opacities, targets, viewmats, Ks, width, height, *,
                      near_plane=0.01, far_plane=1e10):
        """One forward pass per chunk of channels instead of a render and its backward."""
        import torch

        from gautoao_core.splat import cpu
        from gautoao_core.splat.projection import antialias, check_inputs

        check_inputs(means, quats, scales, opacities, means.new_zeros((means.shape[0], 1)), viewmats, Ks,
                     width, height, None)
        self.check_targets(targets, viewmats, width, height)
        with self._threads(), torch.no_grad():
            proj = cpu.project(means, quats, scales, opacities, viewmats, Ks, int(width), int(height),
                               near_plane=near_plane, far_plane=far_plane, eps2d=self.options.eps2d)
            if self.options.rasterize_mode == "antialiased":
                proj = antialias(proj, self.options.eps2d)
            return cpu.weighted_sums(proj, targets, int(width), int(height))
