"""``gsplat`` backend: a thin adapter over ``gsplat.rasterization`` (CUDA only)."""

from __future__ import annotations

from gautoao_core.errors import MissingDependencyError, PluginError
from gautoao_core.interfaces import RasterOutput, Splatter


class GsplatSplatter(Splatter):
    device = "cuda"

    def __init__(self, options) -> None:
        from . import gsplat_check

        reason = gsplat_check()
        if reason is not None:
            if "not installed" in reason:
                raise MissingDependencyError("gsplat", "cuda", what="the gsplat splatter")
            raise PluginError(f"splatter plugin 'gsplat' is not usable here: {reason}")
        self.options = options

    def rasterize(self, means, quats, scales, opacities, colors, viewmats, Ks, width, height, *,
                  near_plane=0.01, far_plane=1e10, backgrounds=None):
        import torch
        from gsplat import rasterization

        from gautoao_core.splat.projection import check_inputs

        check_inputs(means, quats, scales, opacities, colors, viewmats, Ks, width, height, backgrounds)
        o = self.options
        render, alphas, meta = rasterization(
            means, quats, scales, opacities, colors, viewmats, Ks, int(width), int(height),
            near_plane=near_plane, far_plane=far_plane, eps2d=o.eps2d, tile_size=o.tile_size,
            packed=o.packed, rasterize_mode=o.rasterize_mode, render_mode="RGB+ED",
            backgrounds=backgrounds)
        radii = meta["radii"]
        if radii.dim() == 2:  # gsplat < 1.5 reports one radius per Gaussian
            radii = torch.stack([radii, radii], dim=-1)
        meta = dict(meta)
        meta["radii"] = radii.to(torch.int32)
        if not o.packed:
            meta["visible"] = (radii > 0).all(dim=-1)
        meta.setdefault("n_cameras", int(viewmats.shape[0]))
        return RasterOutput(colors=render[..., :-1], depths=render[..., -1:], alphas=alphas, meta=meta)
