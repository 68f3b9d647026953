"""Randomised hard scenes for the splatter parity tests (shared by the test modules)."""

from __future__ import annotations

import math

import torch

from gautoao_core.splat.scenes import intrinsics, look_at

NEAR = 0.1
W, H = 45, 37  # not multiples of 16: partial border tiles


def hard_scene(seed: int, d: int, n: int = 240) -> dict:
    """Gaussians mostly in front of camera 0 (identity pose), with the hard cases mixed in:
    behind the camera, around the near plane, straddling the image border, degenerate (zero)
    scales, zero / below-threshold / near-one / one opacity. Two cameras."""
    g = torch.Generator().manual_seed(seed)

    def rnd(*s):
        return torch.rand(*s, generator=g)

    z = 0.6 + 3.0 * rnd(n)
    tan = 0.5 * W / intrinsics(W, H)[0, 0].item()
    x = (2 * rnd(n) - 1) * tan * z
    y = (2 * rnd(n) - 1) * tan * z * H / W
    kind = (rnd(n) * 10).long()
    z = torch.where(kind == 0, -2.0 * rnd(n), z)  # behind the camera
    z = torch.where(kind == 1, NEAR + (rnd(n) - 0.3) * 0.05, z)  # around the near plane
    edge = (torch.where(rnd(n) < 0.5, -1.0, 1.0)) * tan * (1.0 + 0.15 * (2 * rnd(n) - 1))
    x = torch.where(kind == 2, edge * z, x)  # straddling the left/right border
    y = torch.where(kind == 3, edge * z * H / W, y)  # straddling top/bottom
    means = torch.stack([x, y, z], dim=-1)
    scales = 0.02 * torch.exp(1.2 * torch.randn(n, 3, generator=g))
    scales = torch.where((kind == 4)[:, None] & (torch.arange(3) == 0)[None], 0.0, scales)  # flat
    scales = torch.where((kind == 5)[:, None], torch.zeros_like(scales), scales)  # a point
    big = kind == 6  # large, mostly opaque: saturates pixels (early termination, alpha clamp)
    scales = torch.where(big[:, None], 0.15 + 0.3 * rnd(n, 3), scales)
    opac = 0.05 + 0.9 * rnd(n)
    ok = rnd(n)
    opac = torch.where(ok < 0.08, torch.zeros_like(opac), opac)
    opac = torch.where((ok >= 0.08) & (ok < 0.12), torch.full_like(opac, 0.003), opac)
    opac = torch.where((ok >= 0.12) & (ok < 0.25), 0.99 + 0.0099 * rnd(n), opac)
    opac = torch.where((ok >= 0.25) & (ok < 0.3), torch.ones_like(opac), opac)
    opac = torch.where(big & (ok >= 0.3) & (ok < 0.8), (0.995 + 0.01 * rnd(n)).clamp_max(1.0), opac)
    a = 0.35 * (2 * math.pi * rnd(1).item())
    views = torch.stack([torch.eye(4), look_at((math.sin(a) * 2.5, -0.3, 2.0 - math.cos(a) * 2.5), (0.0, 0.0, 2.0))])
    K = intrinsics(W, H)
    return {
        "means": means, "quats": torch.randn(n, 4, generator=g), "scales": scales, "opacities": opac,
        "colors": rnd(n, d), "viewmats": views, "Ks": K[None].repeat(2, 1, 1),
        "backgrounds": rnd(2, d), "seed": seed,
    }


PARAMS = ("means", "quats", "scales", "opacities", "colors")


def render_and_grads(splatter, sc: dict, weights_seed: int = 123):
    """Render ``sc`` with ``splatter`` and back-propagate a random linear loss of all outputs.
    Returns (outputs dict, grads dict incl. means2d)."""
    p = {k: sc[k].clone().requires_grad_(True) for k in PARAMS}
    out = splatter.rasterize(p["means"], p["quats"], p["scales"], p["opacities"], p["colors"],
                             sc["viewmats"], sc["Ks"], W, H, near_plane=NEAR, far_plane=50.0,
                             backgrounds=sc["backgrounds"])
    out.meta["means2d"].retain_grad()
    g = torch.Generator().manual_seed(weights_seed)
    loss = sum((o * torch.randn(o.shape, generator=g).to(o.device)).sum() for o in (out.colors, out.depths, out.alphas))
    loss.backward()
    grads = {k: p[k].grad for k in PARAMS}
    grads["means2d"] = out.meta["means2d"].grad
    outs = {"colors": out.colors.detach(), "depths": out.depths.detach(), "alphas": out.alphas.detach()}
    return outs, grads, out.meta


def rel_err(a: torch.Tensor, b: torch.Tensor) -> float:
    """||a - b|| / ||b|| (0 when both are 0)."""
    nb = float(b.norm())
    na = float((a - b).norm())
    return 0.0 if nb == 0 and na == 0 else na / max(nb, 1e-12)
