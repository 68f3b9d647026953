"""``torch-ref``: the plain PyTorch tile rasteriser, differentiated by autograd (the test oracle).

Vectorised per tile, not dense all-pairs: each 16x16 tile gathers the Gaussians whose bounding
box touches it (sorted front to back), evaluates the (pixels x listed Gaussians) alpha matrix,
takes transmittance with a cumulative product and blends with one matrix product. The blending
rule is gsplat's: skip ``sigma < 0`` or ``alpha < 1/255``; ``alpha = min(0.999, o exp(-sigma))``;
stop before the Gaussian that would bring transmittance to ``<= 1e-4``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .projection import ALPHA_MAX, ALPHA_THRESHOLD, T_EPS, TILE_SIZE, Projected

if TYPE_CHECKING:
    import torch


def _tile(mean2d, conic, opac, feats, px, py):
    """Blend one tile. mean2d (L,2), conic (L,3), opac (L,), feats (L,K); px, py (P,) centres."""
    import torch

    dx = mean2d[None, :, 0] - px[:, None]  # (P, L)
    dy = mean2d[None, :, 1] - py[:, None]
    sigma = 0.5 * (conic[None, :, 0] * dx * dx + conic[None, :, 2] * dy * dy) + conic[None, :, 1] * dx * dy
    alpha = torch.clamp(opac[None, :] * torch.exp(-sigma), max=ALPHA_MAX)
    valid = (sigma >= 0) & (alpha >= ALPHA_THRESHOLD)
    alpha = torch.where(valid, alpha, torch.zeros_like(alpha))
    with torch.no_grad():  # transmittance only decreases, so "kept" is a prefix of each row
        keep = torch.cumprod(1 - alpha, dim=1) > T_EPS
    alpha = torch.where(keep, alpha, torch.zeros_like(alpha))
    t_after = torch.cumprod(1 - alpha, dim=1)
    t_before = torch.cat([torch.ones_like(t_after[:, :1]), t_after[:, :-1]], dim=1)
    w = alpha * t_before  # (P, L) blending weights
    return w @ feats, t_after[:, -1]


def rasterize_2d(proj: Projected, colors: torch.Tensor, width: int, height: int,
                 tile_size: int = TILE_SIZE) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Blend projected Gaussians. Returns raw colours (C,H,W,D), raw depth sum (C,H,W) and
    final transmittance (C,H,W); background and depth normalisation are added by the caller."""
    import torch

    C, N = proj.depths.shape
    D = colors.shape[1]
    tw, th = (width + tile_size - 1) // tile_size, (height + tile_size - 1) // tile_size
    dev = colors.device
    out_c, out_d, out_t = [], [], []
    for c in range(C):
        # Stable depth order: ties resolved by index, like the fast backends.
        order = torch.sort(proj.depths[c].detach(), stable=True).indices
        rects = proj.tile_rects[c][order]
        feats_all = torch.cat([colors, proj.depths[c][:, None]], dim=1)  # depth blends as one more channel
        rows_c, rows_t = [], []
        for ty in range(th):
            y0, y1 = ty * tile_size, min((ty + 1) * tile_size, height)
            tiles_c, tiles_t = [], []
            for tx in range(tw):
                x0, x1 = tx * tile_size, min((tx + 1) * tile_size, width)
                hit = (rects[:, 0] <= tx) & (tx < rects[:, 2]) & (rects[:, 1] <= ty) & (ty < rects[:, 3])
                ids = order[hit]
                ys, xs = torch.meshgrid(torch.arange(y0, y1, device=dev), torch.arange(x0, x1, device=dev), indexing="ij")
                px = xs.reshape(-1).to(colors.dtype) + 0.5
                py = ys.reshape(-1).to(colors.dtype) + 0.5
                if ids.numel() == 0:
                    blend = torch.zeros(px.shape[0], D + 1, dtype=colors.dtype, device=dev)
                    t_fin = torch.ones(px.shape[0], dtype=colors.dtype, device=dev)
                else:
                    blend, t_fin = _tile(proj.means2d[c][ids], proj.conics[c][ids], proj.opacities[c][ids],
                                         feats_all[ids], px, py)
                tiles_c.append(blend.reshape(y1 - y0, x1 - x0, D + 1))
                tiles_t.append(t_fin.reshape(y1 - y0, x1 - x0))
            rows_c.append(torch.cat(tiles_c, dim=1))
            rows_t.append(torch.cat(tiles_t, dim=1))
        img = torch.cat(rows_c, dim=0)
        out_c.append(img[..., :D])
        out_d.append(img[..., D])
        out_t.append(torch.cat(rows_t, dim=0))
    return torch.stack(out_c), torch.stack(out_d), torch.stack(out_t)
