"""How a Gaussian looks from a camera: SH colour, the shading under a light fixed in W, and the
rigid move of the extrinsic correction (SE(3) and quaternion maths), as torch ops and fused.

:func:`moved_colours_torch` is :func:`moved_params` followed by :func:`rgb_of` (torch ops,
autograd; any device, any SH degree). :func:`moved_colours_fused` computes the same in
:mod:`._numba_colour` with a hand-written backward, for CPU tensors with SH degree 0 or 1: at 18k
Gaussians the torch graph's ops and their backward cost about 25 ms a step on the 2-core VM, as much
as the rasteriser's forward pass. :func:`moved_colours` picks one; the parity tests hold the two
together.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import GautoaoError
from .gaussians import C0
from .losses import _np  # tensor -> contiguous float32 array, as the fused loss takes them

#: First- and second-order real SH constants (the 3DGS convention).
C1 = 0.4886025119029199
C2 = (1.0925484305920792, -1.0925484305920792, 0.31539156525252005, -1.0925484305920792, 0.5462742152960396)


def sh_basis(dirs: Any, n_coef: int) -> Any:
    """(N, n_coef) real SH basis without the constant term, at unit directions (N, 3); degree <= 2."""
    import torch

    x, y, z = dirs.unbind(-1)
    cols = []
    if n_coef >= 3:
        cols += [-C1 * y, C1 * z, -C1 * x]
    if n_coef >= 8:
        cols += [C2[0] * x * y, C2[1] * y * z, C2[2] * (2 * z * z - x * x - y * y), C2[3] * x * z,
                 C2[4] * (x * x - y * y)]
    if n_coef not in (0, 3, 8):
        raise GautoaoError(f"SH with {n_coef + 1} coefficients is not supported (degree 0, 1 or 2)")
    return torch.stack(cols, -1) if cols else dirs[:, :0]


def rgb_of(params: dict[str, Any], cam_centre: Any = None, shading: dict[str, Any] | None = None,
           R_E_W: Any = None) -> Any:
    """(N, 3) colours seen from a camera at ``cam_centre`` (E): SH0 colour (the albedo when shaded),
    times the Lambertian factor ``ambient + diffuse * max(0, n . L_E)`` when ``shading`` is given
    (light direction ``light_W`` fixed in W, ``L_E = R_E_W @ light_W``; two-sided normals facing the
    camera), plus a white Blinn-Phong highlight ``k_s * max(0, n . h)^shininess`` (h = half vector
    of light and view) when the shading model is 'phong', plus the higher-order SH term."""
    base = 0.5 + C0 * params["sh0"]
    d = None
    if cam_centre is not None:
        d = params["means"] - cam_centre[None]
        d = d / d.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    if shading is not None and R_E_W is not None and d is not None:
        n = params["normals"]
        n = n / n.norm(dim=-1, keepdim=True).clamp_min(1e-8)
        n = n * -((n * d).sum(-1, keepdim=True).sign() + 0.5).sign()  # face the camera (d points away)
        L = shading["light_W"] / shading["light_W"].norm().clamp_min(1e-8)
        L_E = R_E_W @ L
        ndl = n @ L_E
        base = base * (shading["ambient"] + shading["diffuse"] * ndl.clamp_min(0.0))[:, None]
        if shading.get("model") == "phong":
            import torch

            h = L_E[None] - d  # light + view (d points from the camera to the Gaussian)
            h = h / h.norm(dim=-1, keepdim=True).clamp_min(1e-8)
            ndh = (n * h).sum(-1).clamp(1e-6, 1.0)
            spec = params["specular"]
            hl = torch.sigmoid(spec[:, 0]) * torch.exp(torch.exp(spec[:, 1]) * torch.log(ndh)) * (ndl > 0)
            base = base + hl[:, None]
    rest = params.get("sh_rest")
    if rest is not None and rest.shape[1] > 0 and d is not None:
        base = base + (sh_basis(d, rest.shape[1])[:, :, None] * rest).sum(1)
    return base.clamp_min(0.0)


def shading_tensors(shading: dict[str, Any] | None) -> dict[str, Any] | None:
    """Shading parameters (lists/floats from meta.json) as tensors."""
    import torch

    if not shading:
        return None
    return {"light_W": torch.tensor(shading["light_W"], dtype=torch.float32),
            "ambient": torch.tensor(float(shading["ambient"])), "diffuse": torch.tensor(float(shading["diffuse"])),
            "model": shading.get("model", "lambert")}



def se3_exp(xi: Any) -> Any:
    """4x4 rigid transform (torch) of a 6-vector (rotation vector, translation): Rodrigues for the
    rotation, the translation taken as it is (a parametrisation, not SE(3)'s exponential map)."""
    import torch

    w, t = xi[:3], xi[3:]
    th = w.norm().clamp_min(1e-12)
    k = w / th
    Kx = torch.zeros(3, 3, dtype=xi.dtype)
    Kx[0, 1], Kx[0, 2], Kx[1, 0], Kx[1, 2], Kx[2, 0], Kx[2, 1] = -k[2], k[1], k[2], -k[0], -k[1], k[0]
    R = torch.eye(3, dtype=xi.dtype) + torch.sin(th) * Kx + (1 - torch.cos(th)) * (Kx @ Kx)
    return torch.cat([torch.cat([R, t[:, None]], 1), torch.eye(4, dtype=xi.dtype)[3:]], 0)


def _quat_of_matrix(R: Any) -> Any:
    """wxyz quaternion (torch) of a rotation matrix close to the identity."""
    import torch

    w = torch.sqrt((1 + R[0, 0] + R[1, 1] + R[2, 2]).clamp_min(1e-12)) / 2
    return torch.stack([w, (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w)])


def _quat_mul(a: Any, b: Any) -> Any:
    """Hamilton product a * b (a (4,), b (N, 4), wxyz)."""
    import torch

    aw, ax, ay, az = a
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                        aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], -1)


def moved_params(params: dict[str, Any], M: Any) -> dict[str, Any]:
    """The parameters of the Gaussians moved by the rigid transform M (4x4 torch, in E)."""
    R, t = M[:3, :3], M[:3, 3]
    out = dict(params)
    out["means"] = params["means"] @ R.T + t
    out["quats"] = _quat_mul(_quat_of_matrix(R), params["quats"])
    out["normals"] = params["normals"] @ R.T
    return out



def moved_colours_torch(params: dict[str, Any], centre: Any, shading: dict[str, Any] | None = None,
                        R_E_W: Any = None, M: Any = None) -> tuple[Any, Any, Any]:
    """(means, quats, colours (N, 3)) of the Gaussians moved by the rigid transform ``M`` (4x4, None:
    not moved), seen from a camera at ``centre``; ``shading``/``R_E_W`` as :func:`rgb_of` takes
    them (``R_E_W`` before the move)."""
    if M is not None:
        params = moved_params(params, M)
        R_E_W = None if R_E_W is None else M[:3, :3] @ R_E_W
    return params["means"], params["quats"], rgb_of(params, centre, shading, R_E_W)


def fused_supported(params: dict[str, Any], shading: dict[str, Any] | None) -> bool:
    """Whether :func:`moved_colours_fused` covers these parameters: CPU tensors, SH degree 0 or 1."""
    rest = params.get("sh_rest")
    n_rest = 0 if rest is None else int(rest.shape[1])
    return params["means"].device.type == "cpu" and n_rest in (0, 3)


_FN = None


def _function():
    import torch

    from . import _numba_colour as k

    class _MovedColours(torch.autograd.Function):
        @staticmethod
        def forward(ctx, means, quats, normals, sh0, rest, spec, R, t, qa, L_E, ambient, diffuse, centre, mode):
            arrs = (_np(means), _np(quats), _np(normals), _np(sh0), _np(rest), _np(spec), _np(R), _np(t), _np(qa),
                    _np(centre), _np(L_E), np.float32(float(ambient)), np.float32(float(diffuse)), int(mode))
            N = means.shape[0]
            outs = (np.empty((N, 3), np.float32), np.empty((N, 4), np.float32), np.empty((N, 3), np.float32))
            k.colour_fwd(*arrs, *outs)
            ctx.arrs = arrs
            ctx.dtypes = [x.dtype for x in (means, quats, normals, sh0, rest, spec, R, t, qa, L_E, ambient, diffuse)]
            return tuple(torch.from_numpy(o) for o in outs)

        @staticmethod
        def backward(ctx, g_means, g_quats, g_col):
            arrs = ctx.arrs
            N = arrs[0].shape[0]

            def grad_in(g, shape):
                return np.zeros(shape, np.float32) if g is None else _np(g)

            gins = (grad_in(g_means, (N, 3)), grad_in(g_quats, (N, 4)), grad_in(g_col, (N, 3)))
            gm, gq, gn = np.zeros((N, 3), np.float32), np.zeros((N, 4), np.float32), np.zeros((N, 3), np.float32)
            gsh, grest, gsp = np.zeros((N, 3), np.float32), np.zeros_like(arrs[4]), np.zeros((N, 2), np.float32)
            shared = np.zeros((N, k.SHARED_COLS), np.float32)
            k.colour_bwd(*arrs, *gins, gm, gq, gn, gsh, grest, gsp, shared)
            tot = shared.sum(axis=0, dtype=np.float64).astype(np.float32)
            outs = (gm, gq, gn, gsh, grest, gsp, tot[0:9].reshape(3, 3), tot[9:12], tot[12:16], tot[16:19],
                    tot[19], tot[20])
            grads = [torch.from_numpy(np.asarray(o)).to(dt) for o, dt in zip(outs, ctx.dtypes, strict=True)]
            return (*grads, None, None)

    return _MovedColours


def moved_colours_fused(params: dict[str, Any], centre: Any, shading: dict[str, Any] | None = None,
                        R_E_W: Any = None, M: Any = None) -> tuple[Any, Any, Any]:
    """:func:`moved_colours_torch` computed by :mod:`._numba_colour` (see :func:`fused_supported`)."""
    import torch

    global _FN
    if _FN is None:
        _FN = _function()

    means = params["means"]
    N = means.shape[0]
    zeros = torch.zeros(N, 3, dtype=means.dtype)
    normals = params.get("normals")
    spec = params.get("specular")
    rest = params.get("sh_rest")
    # as rgb_of: Lambertian whenever shading and R_E_W are given, plus the highlight for 'phong'
    mode = (2 if shading.get("model") == "phong" else 1) if shading is not None and R_E_W is not None else 0
    if M is not None:
        R, t = M[:3, :3], M[:3, 3]
        qa = _quat_of_matrix(R)
        R_E_W = None if R_E_W is None else R @ R_E_W
    else:
        R, t = torch.eye(3, dtype=means.dtype), torch.zeros(3, dtype=means.dtype)
        qa = torch.tensor([1.0, 0.0, 0.0, 0.0], dtype=means.dtype)
    if mode and shading is not None:
        L = shading["light_W"] / shading["light_W"].norm().clamp_min(1e-8)
        L_E, ambient, diffuse = R_E_W @ L, shading["ambient"], shading["diffuse"]
    else:
        L_E, ambient, diffuse = torch.zeros(3), torch.tensor(0.0), torch.tensor(0.0)
    return _FN.apply(means, params["quats"], normals if normals is not None and mode else zeros, params["sh0"],
                     rest if rest is not None else torch.zeros(N, 0, 3), spec if spec is not None and mode == 2
                     else torch.zeros(N, 2), R, t, qa, L_E, ambient, diffuse, centre, mode)


def moved_colours(params: dict[str, Any], centre: Any, shading: dict[str, Any] | None = None, R_E_W: Any = None,
                  M: Any = None, *, fused: bool = True) -> tuple[Any, Any, Any]:
    """The fused version when ``fused`` and :func:`fused_supported`, else the torch one."""
    if fused and fused_supported(params, shading):
        return moved_colours_fused(params, centre, shading, R_E_W, M)
    return moved_colours_torch(params, centre, shading, R_E_W, M)
