"""The functional core shared by the CPU backends: project, blend, add background and depth."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from gautoao_core.interfaces import RasterOutput

from .projection import antialias, check_inputs, project

if TYPE_CHECKING:
    import torch

#: Default low-pass (px^2) and mode of every rasteriser here and of the splatter plugins: the
#: antialiased 0.1 (Mip-Splatting's 2D filter, about a one-pixel box; gsplat's 0.3 classic blurs more).
RASTER_EPS2D = 0.1
RASTER_MODE = "antialiased"

def _blender(name: str) -> Callable:
    """The 2D blending function of a backend: ``fn(proj, colors (N,D), width, height) -> (raw colours
    (C,H,W,D), raw depth sum (C,H,W), final transmittance (C,H,W))``."""
    if name == "torch-ref":
        from .reference import rasterize_2d
    elif name == "cpu":
        from .cpu import rasterize_2d
    else:
        raise ValueError(f"unknown CPU blender '{name}'; known: torch-ref, cpu")
    return rasterize_2d


def rasterize(
    means: torch.Tensor,
    quats: torch.Tensor,
    scales: torch.Tensor,
    opacities: torch.Tensor,
    colors: torch.Tensor,
    viewmats: torch.Tensor,
    Ks: torch.Tensor,
    width: int,
    height: int,
    *,
    near_plane: float = 0.01,
    far_plane: float = 1e10,
    backgrounds: torch.Tensor | None = None,
    backend: str = "cpu",
    eps2d: float = RASTER_EPS2D,
    tile_size: int = 16,
    projection: str = "auto",
    rasterize_mode: str = RASTER_MODE,
) -> RasterOutput:
    """gsplat-like rasterisation on the CPU; shapes as in :class:`gautoao_core.interfaces.Splatter`.

    Returns :class:`RasterOutput` with colors (C,H,W,D) = blend + (1 - alpha) * background,
    depths (C,H,W,1) = sum(w z) / alpha (0 where alpha = 0), alphas (C,H,W,1) and meta
    (means2d (C,N,2) with grad, radii (C,N,2) int32, visible (C,N), depths (C,N), conics (C,N,3),
    width, height, n_cameras, tile_size). ``projection``: "torch" (autograd), "numba" (analytic
    backward, no gradient to viewmats/Ks) or "auto" (numba for the cpu backend, torch otherwise).
    ``rasterize_mode``: "classic" or "antialiased" (:func:`~.projection.antialias`), as gsplat.
    """
    check_inputs(means, quats, scales, opacities, colors, viewmats, Ks, width, height, backgrounds)
    width, height = int(width), int(height)
    projector = project
    if projection == "numba" or (projection == "auto" and backend == "cpu"):
        from .cpu import project as projector
    proj = projector(means, quats, scales, opacities, viewmats, Ks, width, height,
                   near_plane=near_plane, far_plane=far_plane, eps2d=eps2d, tile_size=tile_size)
    if rasterize_mode == "antialiased":
        proj = antialias(proj, eps2d)
    elif rasterize_mode != "classic":
        raise ValueError(f"rasterize_mode must be 'classic' or 'antialiased', got {rasterize_mode!r}")
    blend = _blender(backend)
    raw, depth_sum, T = blend(proj, colors, width, height, tile_size=tile_size)
    alphas = (1.0 - T)[..., None]
    out = raw
    if backgrounds is not None:
        out = raw + T[..., None] * backgrounds[:, None, None, :]
    depths = depth_sum[..., None] / alphas.clamp_min(1e-10)
    meta = {
        "means2d": proj.means2d,
        "radii": proj.radii,
        "visible": proj.visible,
        "depths": proj.depths,
        "conics": proj.conics,
        "width": width,
        "height": height,
        "n_cameras": int(viewmats.shape[0]),
        "tile_size": tile_size,
    }
    return RasterOutput(colors=out, depths=depths, alphas=alphas, meta=meta)
