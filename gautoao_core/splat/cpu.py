"""``cpu``: tile rasteriser in numba with an analytic backward pass (torch.autograd.Function).

Only the 2D blending is custom; projection stays in torch (see projection.py), so autograd
carries the gradients from means2d/conics/depths back to means, quats and scales.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from .projection import TILE_SIZE, Projected

if TYPE_CHECKING:
    import torch

#: Seconds the first call in this process spent compiling or loading the numba kernels (None
#: until then). Reported by ``gautoao bench splat``.
FIRST_USE_S: float | None = None


def _kernels():
    global FIRST_USE_S
    t0 = time.perf_counter()
    from . import _numba_kernels as k

    if FIRST_USE_S is None:
        from . import _numba_projection as kp

        _warm(k, kp)
        FIRST_USE_S = time.perf_counter() - t0
    return k


def _warm(k, kp) -> None:
    """Compile (or load from cache) every kernel on a tiny problem, so timings exclude it."""
    f = np.float32
    d = np.float64
    cam = np.eye(4)[None].copy()
    cam[0, 2, 3] = 2.0
    K = np.array([[[8.0, 0, 4], [0, 8.0, 4], [0, 0, 1]]])
    pts, q, s, o = np.zeros((1, 3), d), np.array([[1.0, 0, 0, 0]]), np.full((1, 3), 0.1), np.full(1, 0.5)
    kp.project_fwd(pts, q, s, o, cam, K, 8, 8, 0.01, 1e10, 0.3, TILE_SIZE, np.zeros((1, 1, 2), f),
                   np.zeros((1, 1, 3), f), np.zeros((1, 1), f), np.zeros((1, 1, 2), np.int32), np.zeros((1, 1, 4), np.int32))
    kp.project_bwd(pts, q, s, cam, K, 8, 8, 0.01, 1e10, 0.3, np.ones((1, 1, 2), f), np.ones((1, 1, 3), f),
                   np.ones((1, 1), f), np.zeros((1, 3), f), np.zeros((1, 4), f), np.zeros((1, 3), f))
    rects = np.array([[[0, 0, 1, 1]]], np.int32)
    order = np.zeros((1, 1), np.int64)
    offsets, ids = k.bin_tiles(rects, order, 1, 1)
    m2 = np.full((1, 1, 2), 4.0, f)
    con = np.array([[[1.0, 0.0, 1.0]]], f)
    op = np.full((1, 1), 0.5, f)
    col = np.ones((1, 3), f)
    dep = np.ones((1, 1), f)
    rad = np.full((1, 1, 2), 3, np.int32)
    oc, od = np.zeros((1, 8, 8, 3), f), np.zeros((1, 8, 8), f)
    ot, ol = np.zeros((1, 8, 8), f), np.zeros((1, 8, 8), np.int32)
    k.raster_fwd(m2, con, op, col, dep, rad, offsets, ids, 8, 8, 1, 1, oc, od, ot, ol)
    pairs = np.zeros((len(ids), 2), f)
    k.raster_weighted_sums(m2, con, op, rad, offsets, ids, 8, 8, 1, 1, np.ones((1, 8, 8, 2), f), pairs)
    k.sum_pairs(ids, pairs, np.zeros((1, 2), f))
    P = _threads()
    k.raster_bwd(m2, con, op, col, dep, rad, offsets, ids, 8, 8, 1, 1, ot, ol, np.ones_like(oc), np.ones_like(od),
                 np.ones_like(ot), np.zeros((P, 1, 1, 2), f), np.zeros((P, 1, 1, 3), f), np.zeros((P, 1, 1), f),
                 np.zeros((P, 1, 3), f), np.zeros((P, 1, 1), f))


def _threads() -> int:
    import numba

    return int(numba.get_num_threads())


def depth_order(depths: torch.Tensor) -> np.ndarray:
    """(C, N) int64: each camera's Gaussians front to back, ties by index, i.e. what a stable sort of
    ``depths`` (C, N) gives, for any float32 values (-0.0 sorts before +0.0, the one difference).

    Each depth's bits are mapped to a uint32 whose order is the float order, then joined with the
    Gaussian's index into one uint64 key: numpy sorts 64-bit integers with its vectorised sort, about a
    tenth of a stable float sort's time at the fit's 18k Gaussians (which ran every step)."""
    d = np.ascontiguousarray(depths.detach().cpu().numpy(), np.float32)
    bits = d.view(np.uint32)
    # negative floats: flip every bit (larger magnitude sorts first); others: set the sign bit
    ordered = np.where(bits >> 31 == 1, ~bits, bits | np.uint32(0x80000000)).astype(np.uint64)
    keys = (ordered << np.uint64(32)) | np.arange(d.shape[1], dtype=np.uint64)
    return (np.sort(keys, axis=1) & np.uint64(0xFFFFFFFF)).astype(np.int64)


def _np(t: torch.Tensor, dtype=np.float32) -> np.ndarray:
    return np.ascontiguousarray(t.detach().cpu().numpy(), dtype=dtype)


def _make_function():
    import torch

    class _Raster(torch.autograd.Function):
        @staticmethod
        def forward(ctx, means2d, conics, opac, colors, depths, radii, tile_rects, width, height):
            k = _kernels()
            C, N = depths.shape
            D = colors.shape[1]
            tx, ty = (width + TILE_SIZE - 1) // TILE_SIZE, (height + TILE_SIZE - 1) // TILE_SIZE
            order = depth_order(depths)
            offsets, ids = k.bin_tiles(_np(tile_rects, np.int32), order, tx, ty)
            arrs = (_np(means2d), _np(conics), _np(opac), _np(colors), _np(depths), _np(radii, np.int32))
            oc = np.zeros((C, height, width, D), np.float32)
            od = np.zeros((C, height, width), np.float32)
            ot = np.ones((C, height, width), np.float32)
            ol = np.zeros((C, height, width), np.int32)
            k.raster_fwd(*arrs, offsets, ids, width, height, tx, ty, oc, od, ot, ol)
            ctx.saved = (arrs, offsets, ids, ot, ol, width, height, tx, ty)
            ctx.threads = _threads()  # the backward runs with the same thread count
            ctx.dtypes = (means2d.dtype, conics.dtype, opac.dtype, colors.dtype, depths.dtype)
            return torch.from_numpy(oc), torch.from_numpy(od), torch.from_numpy(ot)

        @staticmethod
        def backward(ctx, g_col, g_dep, g_T):
            import numba

            k = _kernels()
            arrs, offsets, ids, ot, ol, width, height, tx, ty = ctx.saved
            m2, con, op, col, dep, _ = arrs
            C, N = dep.shape
            D = col.shape[1]
            shape = (C, height, width)
            gc = _np(g_col) if g_col is not None else np.zeros(shape + (D,), np.float32)
            gd = _np(g_dep) if g_dep is not None else np.zeros(shape, np.float32)
            gt = _np(g_T) if g_T is not None else np.zeros(shape, np.float32)
            P = ctx.threads
            bufs = (np.zeros((P, C, N, 2), np.float32), np.zeros((P, C, N, 3), np.float32),
                    np.zeros((P, C, N), np.float32), np.zeros((P, N, D), np.float32),
                    np.zeros((P, C, N), np.float32))
            old_threads = numba.get_num_threads()
            numba.set_num_threads(P)
            old = numba.set_parallel_chunksize(1)  # tiles differ a lot in cost: hand them out one by one
            try:
                k.raster_bwd(*arrs, offsets, ids, width, height, tx, ty, ot, ol, gc, gd, gt, *bufs)
            finally:
                numba.set_parallel_chunksize(old)
                numba.set_num_threads(old_threads)
            outs = [torch.from_numpy(b.sum(axis=0) if P > 1 else b[0]).to(dt) for b, dt in
                    zip(bufs, (ctx.dtypes[0], ctx.dtypes[1], ctx.dtypes[2], ctx.dtypes[3], ctx.dtypes[4]), strict=True)]
            return outs[0], outs[1], outs[2], outs[3], outs[4], None, None, None, None

    return _Raster


_FN = None


def rasterize_2d(proj: Projected, colors: torch.Tensor, width: int, height: int,
                 tile_size: int = TILE_SIZE) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Same contract as :func:`gautoao_core.splat.reference.rasterize_2d`, computed by numba."""
    global _FN
    if tile_size != TILE_SIZE:
        raise ValueError(f"the cpu kernels are built for {TILE_SIZE}x{TILE_SIZE} tiles")
    if _FN is None:
        _FN = _make_function()
    return _FN.apply(proj.means2d, proj.conics, proj.opacities, colors, proj.depths, proj.radii,
                     proj.tile_rects, int(width), int(height))


#: Upper bound of the per-entry buffer of :func:`weighted_sums` (bytes); more channels than fit
#: are done in several passes.
PAIR_BUFFER_BYTES = 256 * 2**20


def weighted_sums(proj: Projected, targets: torch.Tensor, width: int, height: int) -> torch.Tensor:
    """(N, F) sums of blending weight x ``targets`` (C, H, W, F) per Gaussian, in one forward pass
    per chunk of channels (:func:`._numba_kernels.raster_weighted_sums`); same pixels and weights
    as :func:`rasterize_2d`. Deterministic for any thread count."""
    import torch

    k = _kernels()
    C, N = proj.depths.shape
    F = int(targets.shape[-1])
    tx, ty = (width + TILE_SIZE - 1) // TILE_SIZE, (height + TILE_SIZE - 1) // TILE_SIZE
    order = depth_order(proj.depths)
    offsets, ids = k.bin_tiles(_np(proj.tile_rects, np.int32), order, tx, ty)
    m2, con, op, rad = _np(proj.means2d), _np(proj.conics), _np(proj.opacities), _np(proj.radii, np.int32)
    tgt = _np(targets)
    out = np.zeros((N, F), np.float32)
    chunk = max(1, min(F, PAIR_BUFFER_BYTES // (4 * max(len(ids), 1))))
    for a in range(0, F, chunk):
        b = min(F, a + chunk)
        pairs = np.zeros((len(ids), b - a), np.float32)
        k.raster_weighted_sums(m2, con, op, rad, offsets, ids, width, height, tx, ty,
                               tgt if b - a == F else np.ascontiguousarray(tgt[..., a:b]), pairs)
        part = np.zeros((N, b - a), np.float32)
        k.sum_pairs(ids, pairs, part)
        out[:, a:b] = part
    return torch.from_numpy(out)


def _make_projection():
    import torch

    class _Project(torch.autograd.Function):
        @staticmethod
        def forward(ctx, means, quats, scales, opacities, viewmats, Ks, width, height, near, far, eps2d):
            from . import _numba_projection as kp

            _kernels()
            C, N = viewmats.shape[0], means.shape[0]
            arrs = (np.ascontiguousarray(means.detach().numpy(), np.float64),
                    np.ascontiguousarray(quats.detach().numpy(), np.float64),
                    np.ascontiguousarray(scales.detach().numpy(), np.float64))
            cams = (np.ascontiguousarray(viewmats.detach().numpy(), np.float64),
                    np.ascontiguousarray(Ks.detach().numpy(), np.float64))
            m2 = np.zeros((C, N, 2), np.float32)
            con = np.zeros((C, N, 3), np.float32)
            dep = np.zeros((C, N), np.float32)
            rad = np.zeros((C, N, 2), np.int32)
            rects = np.zeros((C, N, 4), np.int32)
            kp.project_fwd(*arrs, np.ascontiguousarray(opacities.detach().numpy(), np.float64), *cams,
                           width, height, float(near), float(far), float(eps2d), TILE_SIZE, m2, con, dep, rad, rects)
            ctx.saved = (arrs, cams, width, height, float(near), float(far), float(eps2d))
            ctx.dtypes = (means.dtype, quats.dtype, scales.dtype)
            r, t = torch.from_numpy(rad), torch.from_numpy(rects)
            ctx.mark_non_differentiable(r, t)
            return torch.from_numpy(m2), torch.from_numpy(con), torch.from_numpy(dep), r, t

        @staticmethod
        def backward(ctx, g_m2, g_con, g_dep, _r, _t):
            from . import _numba_projection as kp

            arrs, cams, width, height, near, far, eps2d = ctx.saved
            C, N = cams[0].shape[0], arrs[0].shape[0]
            gm2 = _np(g_m2) if g_m2 is not None else np.zeros((C, N, 2), np.float32)
            gcon = _np(g_con) if g_con is not None else np.zeros((C, N, 3), np.float32)
            gdep = _np(g_dep) if g_dep is not None else np.zeros((C, N), np.float32)
            out = (np.zeros((N, 3), np.float32), np.zeros((N, 4), np.float32), np.zeros((N, 3), np.float32))
            kp.project_bwd(*arrs, *cams, width, height, near, far, eps2d, gm2, gcon, gdep, *out)
            gm, gq, gs = (torch.from_numpy(o).to(dt) for o, dt in zip(out, ctx.dtypes, strict=True))
            return gm, gq, gs, None, None, None, None, None, None, None, None

    return _Project


_PROJ = None


def project(means, quats, scales, opacities, viewmats, Ks, width, height, near_plane=0.01, far_plane=1e10,
            eps2d=0.3, tile_size=TILE_SIZE) -> Projected:
    """Numba version of :func:`gautoao_core.splat.projection.project` (same contract), with an
    analytic backward to means, quats and scales; ``means2d`` is the Function's output, so it is a
    graph intermediate that receives gradients. No gradient reaches viewmats or Ks."""
    global _PROJ
    if tile_size != TILE_SIZE:
        raise ValueError(f"the cpu kernels are built for {TILE_SIZE}x{TILE_SIZE} tiles")
    if _PROJ is None:
        _PROJ = _make_projection()
    m2, con, dep, rad, rects = _PROJ.apply(means, quats, scales, opacities, viewmats, Ks, int(width), int(height),
                                          near_plane, far_plane, eps2d)
    C = viewmats.shape[0]
    return Projected(means2d=m2, conics=con, depths=dep, radii=rad, opacities=opacities[None, :].expand(C, -1),
                     tile_rects=rects)
