"""Random Gaussian scenes and cameras for tests and benchmarks (deterministic per seed)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import torch


def look_at(eye, target=(0.0, 0.0, 0.0), up=(0.0, -1.0, 0.0)) -> torch.Tensor:
    """(4, 4) world-to-camera matrix (OpenCV axes: z forward, y down) looking from eye at target."""
    import torch

    eye = torch.as_tensor(eye, dtype=torch.float32)
    target = torch.as_tensor(target, dtype=torch.float32)
    z = target - eye
    z = z / z.norm()
    x = torch.linalg.cross(z, torch.as_tensor(up, dtype=torch.float32))
    if x.norm() < 1e-6:
        x = torch.linalg.cross(z, torch.tensor([1.0, 0.0, 0.0]))
    x = x / x.norm()
    y = torch.linalg.cross(z, x)
    R = torch.stack([x, y, z])  # rows: camera axes in world coordinates
    m = torch.eye(4)
    m[:3, :3] = R
    m[:3, 3] = -R @ eye
    return m


def intrinsics(width: int, height: int, fov_deg: float = 60.0) -> torch.Tensor:
    """(3, 3) pinhole K with the given horizontal field of view, principal point at the centre."""
    import torch

    f = 0.5 * width / math.tan(math.radians(fov_deg) / 2)
    return torch.tensor([[f, 0.0, width / 2], [0.0, f, height / 2], [0.0, 0.0, 1.0]])


def random_scene(n: int, d: int, seed: int = 0, extent: float = 1.0, scale: float | None = None,
                 opacity: tuple[float, float] = (0.05, 0.95)) -> dict[str, torch.Tensor]:
    """N Gaussians uniform in a cube of half-size ``extent`` at the origin, with log-normal scales
    around ``scale`` (default: ``0.5 * extent / n**(1/3)``, i.e. a few overlapping layers),
    random rotations, uniform opacities and colours in [0, 1]. Keys: means, quats, scales,
    opacities, colors (shapes (N,3), (N,4), (N,3), (N,), (N,D))."""
    import torch

    g = torch.Generator().manual_seed(seed)
    s0 = scale if scale is not None else 0.5 * extent / n ** (1 / 3)
    return {
        "means": (torch.rand(n, 3, generator=g) * 2 - 1) * extent,
        "quats": torch.randn(n, 4, generator=g),
        "scales": s0 * torch.exp(0.5 * torch.randn(n, 3, generator=g)),
        "opacities": opacity[0] + (opacity[1] - opacity[0]) * torch.rand(n, generator=g),
        "colors": torch.rand(n, d, generator=g),
    }


def ring_cameras(n_cams: int, width: int, height: int, radius: float = 3.0, fov_deg: float = 60.0,
                 elevation: float = 0.3) -> tuple[torch.Tensor, torch.Tensor]:
    """(C,4,4) view matrices on a ring around the origin looking at it, and (C,3,3) Ks."""
    import torch

    views = []
    for i in range(n_cams):
        a = 2 * math.pi * i / n_cams
        eye = (radius * math.cos(a), -elevation * radius, radius * math.sin(a))
        views.append(look_at(eye))
    K = intrinsics(width, height, fov_deg)
    return torch.stack(views), K[None].repeat(n_cams, 1, 1)
