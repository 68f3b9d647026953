"""EWA projection of 3D Gaussians to 2D, in plain torch ops (autograd differentiates it).

``torch-ref`` uses this function; the ``cpu`` backend uses a numba twin with an analytic backward
(:func:`gautoao_core.splat.cpu.project`, same contract), and the parity tests hold the two together.
Either way ``means2d`` is a real intermediate of the graph (it receives gradients for
densification).

Conventions follow gsplat 1.5 ("classic" mode):

* quaternions wxyz, normalised here; scales linear; covariance ``R diag(s)^2 R^T``;
* view matrices world-to-camera in OpenCV axes; Gaussians with camera z outside
  ``[near_plane, far_plane]`` are culled;
* perspective Jacobian evaluated at the mean, with x/z and y/z clamped to 1.3 x the half field of
  view (keeps huge off-screen Gaussians from exploding);
* a low-pass (``eps2d`` px^2; gsplat's default 0.3) added to the 2D covariance's diagonal; the
  splatter plugins default to 0.1 with the opacity rescaled by :func:`antialias` (gsplat's
  "antialiased" mode), see ``plugins/splatters``;
* opacity-aware bounding box: ``radius = ceil(extend * sqrt(cov2d_ii))`` with
  ``extend = min(3.33, sqrt(2 ln(255 o)))``, so every pixel whose alpha passes the 1/255 threshold
  lies inside the box; Gaussians with opacity < 1/255 or a box entirely off-screen are culled
  (radius 0).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from gautoao_core.errors import ShapeError

if TYPE_CHECKING:
    import torch

#: Pixel tile edge used for binning by every backend (gsplat's default).
TILE_SIZE = 16
#: Low-pass filter added to the 2D covariance diagonal, px^2 (gsplat ``eps2d``).
EPS2D = 0.3
#: Alpha below which a Gaussian is skipped at a pixel (gsplat ``ALPHA_THRESHOLD``).
ALPHA_THRESHOLD = 1.0 / 255.0
#: Alpha is clamped to this value (keeps ``1 - alpha`` invertible for the backward pass).
ALPHA_MAX = 0.999
#: A pixel stops blending once its transmittance would fall to or below this value.
T_EPS = 1e-4
#: Largest bounding-box extent in standard deviations.
MAX_EXTEND = 3.33


@dataclass
class Projected:
    """Per-camera 2D Gaussians (C cameras, N Gaussians).

    means2d (C, N, 2) pixel coordinates (pixel centres at +0.5); conics (C, N, 3) upper triangle
    (a, b, c) of the inverse 2D covariance; depths (C, N) camera z; radii (C, N, 2) int32 box
    half-sizes in pixels, 0 = culled; opacities (C, N) (the input, broadcast per camera);
    tile_rects (C, N, 4) int32 ``(tx0, ty0, tx1, ty1)`` half-open tile ranges touched (empty when
    culled).
    """

    means2d: torch.Tensor
    conics: torch.Tensor
    depths: torch.Tensor
    radii: torch.Tensor
    opacities: torch.Tensor
    tile_rects: torch.Tensor

    @property
    def visible(self) -> torch.Tensor:
        return (self.radii > 0).all(dim=-1)


def antialias(proj: Projected, eps2d: float) -> Projected:
    """Mip-Splatting's 2D filter (gsplat ``rasterize_mode="antialiased"``): scale each opacity by
    ``sqrt(det(S) / det(S + eps2d I))``, S the undilated 2D covariance, so that dilating a Gaussian
    spreads its mass instead of adding to it: its footprint integrates like the Gaussian over a
    pixel-sized filter. Differentiable through the conics (which every backend's projection
    differentiates).

    With conic (a, b, c) = inv(S + eps2d I), the ratio is ``1 - eps2d (a + c) + eps2d^2 (a c - b^2)``
    (the characteristic polynomial of S + eps2d I at eps2d, divided by its determinant)."""
    import dataclasses

    a, b, c = proj.conics.unbind(-1)
    ratio = 1.0 - eps2d * (a + c) + eps2d * eps2d * (a * c - b * b)
    # floor 1e-12: a point Gaussian (S = 0) gets scale 1e-6 and a finite gradient (as gsplat's 1e-6)
    return dataclasses.replace(proj, opacities=proj.opacities * ratio.clamp_min(1e-12).sqrt())


def check_inputs(means, quats, scales, opacities, colors, viewmats, Ks, width, height, backgrounds=None) -> None:
    """Raise :class:`ShapeError` naming the expected layout when an argument is malformed."""
    import torch

    def shape(name: str, t, want: tuple) -> None:
        if not isinstance(t, torch.Tensor):
            raise ShapeError(f"{name}: expected a torch.Tensor, got {type(t).__name__}")
        ok = t.dim() == len(want) and all(w is None or w == s for w, s in zip(want, t.shape, strict=False))
        if not ok:
            pretty = "x".join("?" if w is None else str(w) for w in want)
            raise ShapeError(f"{name}: expected shape {pretty}, got {'x'.join(map(str, t.shape)) or 'scalar'}")
        if not t.is_floating_point():
            raise ShapeError(f"{name}: expected a floating-point tensor, got {t.dtype}")

    shape("means", means, (None, 3))
    n = means.shape[0]
    shape("quats", quats, (n, 4))
    shape("scales", scales, (n, 3))
    shape("opacities", opacities, (n,))
    shape("colors", colors, (n, None))
    if colors.shape[1] < 1:
        raise ShapeError("colors: expected at least one channel (N, D) with D >= 1")
    shape("viewmats", viewmats, (None, 4, 4))
    c = viewmats.shape[0]
    shape("Ks", Ks, (c, 3, 3))
    if backgrounds is not None:
        shape("backgrounds", backgrounds, (c, colors.shape[1]))
    if int(width) < 1 or int(height) < 1:
        raise ShapeError(f"image size must be positive, got width={width} height={height}")


def quat_to_rotmat(quats: torch.Tensor) -> torch.Tensor:
    """(N, 4) wxyz quaternions (any norm) -> (N, 3, 3) rotation matrices."""
    import torch

    q = quats / quats.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    w, x, y, z = q.unbind(-1)
    rows = [
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ]
    return torch.stack(rows, dim=-1).reshape(q.shape[:-1] + (3, 3))


def covariance3d(quats: torch.Tensor, scales: torch.Tensor) -> torch.Tensor:
    """(N, 4) wxyz, (N, 3) linear scales -> (N, 3, 3) world covariance ``R S S R^T``."""
    m = quat_to_rotmat(quats) * scales[:, None, :]
    return m @ m.transpose(-1, -2)


def project(
    means: torch.Tensor,
    quats: torch.Tensor,
    scales: torch.Tensor,
    opacities: torch.Tensor,
    viewmats: torch.Tensor,
    Ks: torch.Tensor,
    width: int,
    height: int,
    near_plane: float = 0.01,
    far_plane: float = 1e10,
    eps2d: float = EPS2D,
    tile_size: int = TILE_SIZE,
) -> Projected:
    """Project N Gaussians into C pinhole cameras (see module docstring for the conventions).

    Computes in float64 and returns the input's dtype, as the numba twin does: the covariance of a
    flat Gaussian is a small difference of large terms, and float32 there moves its
    :func:`antialias` scale by several per cent."""
    import torch

    out_dtype = means.dtype
    means, quats, scales, viewmats, Ks = (t.double() for t in (means, quats, scales, viewmats, Ks))
    C = viewmats.shape[0]
    R = viewmats[:, :3, :3]  # (C, 3, 3)
    t = viewmats[:, :3, 3]  # (C, 3)
    # Small matrix products as broadcast multiply + sum: much faster than batched matmul on
    # millions of 3x3 matrices on the CPU, in the forward and in autograd's backward.
    pc = (R[:, None, :, :] * means[None, :, None, :]).sum(-1) + t[:, None, :]  # (C, N, 3)
    x, y, z = pc.unbind(-1)
    in_range = (z >= near_plane) & (z <= far_plane)
    # Culled entries get a harmless z so that no inf/NaN reaches the backward pass.
    zs = torch.where(in_range, z, torch.ones_like(z))

    fx, fy = Ks[:, 0, 0, None], Ks[:, 1, 1, None]
    cx, cy = Ks[:, 0, 2, None], Ks[:, 1, 2, None]
    tan_x, tan_y = 0.5 * width / fx, 0.5 * height / fy
    lim_xp, lim_xn = (width - cx) / fx + 0.3 * tan_x, cx / fx + 0.3 * tan_x
    lim_yp, lim_yn = (height - cy) / fy + 0.3 * tan_y, cy / fy + 0.3 * tan_y
    rz = 1.0 / zs
    u, v = x * rz, y * rz
    # Jacobian of the projection at the mean, x/z and y/z clamped (gsplat's persp_proj).
    uc = torch.maximum(torch.minimum(u, lim_xp), -lim_xn)
    vc = torch.maximum(torch.minimum(v, lim_yp), -lim_yn)
    j00, j02 = fx * rz, -fx * uc * rz  # row 0: (fx/z, 0, -fx tx/z^2) with tx = z * uc
    j11, j12 = fy * rz, -fy * vc * rz
    # T = J @ R_view, rows (C, N, 3)
    Rc = R[:, None]  # (C, 1, 3, 3)
    T0 = j00[..., None] * Rc[..., 0, :] + j02[..., None] * Rc[..., 2, :]
    T1 = j11[..., None] * Rc[..., 1, :] + j12[..., None] * Rc[..., 2, :]
    M = quat_to_rotmat(quats) * scales[:, None, :]  # (N, 3, 3) = R_q diag(s)
    A0 = (T0[..., :, None] * M[None]).sum(-2)  # (C, N, 3) = row 0 of T @ M
    A1 = (T1[..., :, None] * M[None]).sum(-2)
    a = (A0 * A0).sum(-1) + eps2d
    b = (A0 * A1).sum(-1)
    c = (A1 * A1).sum(-1) + eps2d
    det = a * c - b * b
    good = in_range & (det > 0)
    det_s = torch.where(good, det, torch.ones_like(det))
    conics = torch.stack([c / det_s, -b / det_s, a / det_s], dim=-1)
    means2d = torch.stack([fx * u + cx, fy * v + cy], dim=-1)

    with torch.no_grad():
        op = opacities.detach()[None, :].expand(C, -1)
        good = good & (op >= ALPHA_THRESHOLD)
        extend = torch.sqrt(2.0 * torch.log(op.clamp_min(ALPHA_THRESHOLD) / ALPHA_THRESHOLD)).clamp_max(MAX_EXTEND)
        rx = torch.ceil(extend * torch.sqrt(a.detach().clamp_min(0)))
        ry = torch.ceil(extend * torch.sqrt(c.detach().clamp_min(0)))
        mx, my = means2d.detach().unbind(-1)
        good = good & ~((rx <= 0) & (ry <= 0))
        good = good & (mx + rx > 0) & (mx - rx < width) & (my + ry > 0) & (my - ry < height)
        good = good & torch.isfinite(mx) & torch.isfinite(my)
        radii = torch.stack([rx, ry], dim=-1).where(good[..., None], torch.zeros_like(rx)[..., None])
        radii = radii.to(torch.int32)
        tw, th = (width + tile_size - 1) // tile_size, (height + tile_size - 1) // tile_size
        tx0 = torch.floor((mx - rx) / tile_size).clamp(0, tw)
        tx1 = torch.ceil((mx + rx) / tile_size).clamp(0, tw)
        ty0 = torch.floor((my - ry) / tile_size).clamp(0, th)
        ty1 = torch.ceil((my + ry) / tile_size).clamp(0, th)
        rects = torch.stack([tx0, ty0, tx1, ty1], dim=-1)
        rects = rects.where(good[..., None], torch.zeros_like(rects)).to(torch.int32)
    return Projected(means2d=means2d.to(out_dtype), conics=conics.to(out_dtype), depths=z.to(out_dtype),
                     radii=radii, opacities=opacities[None, :].expand(C, -1), tile_rects=rects)
