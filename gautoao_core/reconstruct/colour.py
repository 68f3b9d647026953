"""The Gaussians one fit step renders: moved by the extrinsic correction and coloured for the view.

:func:`moved_colours_torch` is :func:`.fit.moved_params` followed by :func:`.fit.rgb_of` (torch
ops, autograd; any device, any SH degree). :func:`moved_colours_fused` computes the same in
:mod:`._numba_colour` with a hand-written backward, for CPU tensors with SH degree 0 or 1: at 18k
Gaussians the torch graph's ops and their backward cost about 25 ms a step on the 2-core VM, as much
as the rasteriser's forward pass. :func:`moved_colours` picks one; the parity tests hold the two
together.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .losses import _np  # tensor -> contiguous float32 array, as the fused loss takes them


def moved_colours_torch(params: dict[str, Any], centre: Any, shading: dict[str, Any] | None = None,
                        R_E_W: Any = None, M: Any = None) -> tuple[Any, Any, Any]:
    """(means, quats, colours (N, 3)) of the Gaussians moved by the rigid transform ``M`` (4x4, None:
    not moved), seen from a camera at ``centre``; ``shading``/``R_E_W`` as :func:`.fit.rgb_of` takes
    them (``R_E_W`` before the move)."""
    from .fit import moved_params, rgb_of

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
    from .fit import _quat_of_matrix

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
