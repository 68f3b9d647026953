"""Numba kernels of the ``cpu`` backend: tile binning, forward blending, analytic backward.

Layout (C cameras, N Gaussians, D channels, H x W pixels, 16 x 16 tiles): means2d (C,N,2),
conics (C,N,3), opac (C,N), colors (N,D), depths (C,N) float32; radii (C,N,2) int32; tile lists
``offsets`` (C*tiles+1,) int64 and ``ids`` (n_isect,) int32, each tile's Gaussians front to back.

Work split: one tile per parallel iteration. Inside a tile the loop runs over the tile's Gaussians
(outer) and only the pixels of that Gaussian's bounding box (inner), and in each box row only the
span that the ellipse of alpha >= 1/255 may reach (:func:`_span`): the box holds every pixel
whose alpha passes 1/255 (see projection.py), so the result equals gsplat's all-pixels-of-the-tile
rule while doing far less work. The tile stops once all its pixels are saturated (T <= 1e-4).
Backward walks each tile back to front, rebuilding transmittance by division (alpha <= 0.999),
and accumulates gradients into per-thread buffers that are summed afterwards (no atomics).

Compiled with ``cache=True``: the first use in a fresh environment compiles these kernels and the
projection kernels (:mod:`._numba_projection`) in about 10-20 s on 2 cores (18.6 s measured on a
busy 2-core machine; ``gautoao bench splat`` measures it again into an empty cache); later
processes load the cache in about 0.5 s. The cache is under ``~/.cache/gautoao/numba`` or
``NUMBA_CACHE_DIR`` (:mod:`gautoao_core.kernel_cache`); when no cache location works the kernels
are compiled without caching (every process pays the compile cost once).
"""

from __future__ import annotations

import math
import os

import numba
import numpy as np
from numba import njit, prange

# Prefer OpenMP, then numba's own workqueue: the TBB found on common Debian systems is too old for
# numba and trying it first prints a NumbaWarning at the first parallel call. NUMBA_THREADING_LAYER
# set by the user still wins.
if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]  # type: ignore[attr-defined]

from .projection import ALPHA_MAX, ALPHA_THRESHOLD, T_EPS, TILE_SIZE

_F = np.float32
_HALF = _F(0.5)
_ONE = _F(1.0)
_ZERO = _F(0.0)
_AMAX = _F(ALPHA_MAX)
_ATHR = _F(ALPHA_THRESHOLD)
_TEPS = _F(T_EPS)
_TS = TILE_SIZE


def _jit(**kw):
    """njit with on-disk caching when some cache location is writable, else without."""

    def deco(fn):
        try:
            return njit(cache=True, **kw)(fn)
        except RuntimeError:  # numba: "cannot cache function ...: no locator available"
            return njit(cache=False, **kw)(fn)

    return deco


@_jit()
def bin_tiles(rects, order, tiles_x, tiles_y):
    """Per-tile Gaussian lists. rects (C,N,4) int32 half-open tile ranges, order (C,N) int64
    front-to-back order per camera. Returns offsets (C*T+1,) int64 and ids (n_isect,) int32."""
    C, N = rects.shape[0], rects.shape[1]
    nt = tiles_x * tiles_y
    counts = np.zeros(C * nt + 1, np.int64)
    for c in range(C):
        for g in range(N):
            for ty in range(rects[c, g, 1], rects[c, g, 3]):
                for tx in range(rects[c, g, 0], rects[c, g, 2]):
                    counts[c * nt + ty * tiles_x + tx + 1] += 1
    offsets = np.cumsum(counts)
    cursor = offsets[:-1].copy()
    ids = np.empty(offsets[-1], np.int32)
    for c in range(C):
        for k in range(N):
            g = order[c, k]
            for ty in range(rects[c, g, 1], rects[c, g, 3]):
                for tx in range(rects[c, g, 0], rects[c, g, 2]):
                    t = c * nt + ty * tiles_x + tx
                    ids[cursor[t]] = g
                    cursor[t] += 1
    return offsets, ids


@_jit(inline="always")
def _box(m, r, lo, hi):
    """Pixel range [a, b) inside [lo, hi) whose centres may lie in [m - r, m + r] (1 px margin)."""
    a = int(math.floor(m - r - _HALF)) - 1
    b = int(math.ceil(m + r - _HALF)) + 2
    return max(a, lo), min(b, hi)


@_jit(inline="always")
def _smax(o):
    """A sigma beyond which o * exp(-sigma) is surely below the 1/255 threshold: skips the exp
    for the box pixels outside the ellipse. The exact test still decides the pixels below it
    (the margin, 1e-3 + 1e-4 relative, dwarfs float32 rounding), so results are unchanged."""
    if o < _ATHR:
        return _F(-1.0)
    s = _F(math.log(o / _ATHR))
    return s + _F(1e-3) + s * _F(1e-4)


@_jit(inline="always")
def _span(dy, ca, cb, cc, smax, mx, xa, xb):
    """The part [xs, xe) of the box row [xa, xb) at offset dy = my - (py + 0.5) where the ellipse
    sigma(dx) = a dx^2 / 2 + b dx dy + c dy^2 / 2 <= smax may hold (dx = mx - (px + 0.5)), with a
    pixel of margin; empty when the row misses it. The Gaussians of a fit are a few pixels wide, and
    about four fifths of their box pixels lie outside the ellipse: this skips them. The exact test
    still decides the pixels inside, so the result is the same as looping over the whole box."""
    if ca < _F(1e-4):  # nearly degenerate along x: keep the box row
        return xa, xb
    disc = cb * cb * dy * dy - ca * (cc * dy * dy - _F(2.0) * smax)
    if disc < _ZERO:
        return xa, xa
    rt = _F(math.sqrt(disc))
    d_lo = (-cb * dy - rt) / ca
    d_hi = (-cb * dy + rt) / ca
    xs = int(math.floor(mx - _HALF - d_hi)) - 1
    xe = int(math.ceil(mx - _HALF - d_lo)) + 2
    return max(xs, xa), min(max(xe, xa), xb)


@_jit(inline="always")
def _tile(t, nt, tiles_x, width, height):
    """(camera, x0, y0, x1, y1) of flat tile index t: the tile's half-open pixel ranges."""
    c = t // nt
    tt = t - c * nt
    ty = tt // tiles_x
    tx = tt - ty * tiles_x
    x0 = tx * _TS
    y0 = ty * _TS
    return c, x0, y0, min(x0 + _TS, width), min(y0 + _TS, height)


@_jit(parallel=True)
def raster_fwd(means2d, conics, opac, colors, depths, radii, offsets, ids, width, height, tiles_x, tiles_y,
               out_col, out_dep, out_T, out_last):
    """Front-to-back blending. Writes out_col (C,H,W,D) (no background), out_dep (C,H,W) sum of
    w*z, out_T (C,H,W) final transmittance, out_last (C,H,W) int32 = 1 + list index of the last
    Gaussian blended at each pixel (0 = none); every pixel of the tiles is written."""
    D = colors.shape[1]
    nt = tiles_x * tiles_y
    ntot = out_col.shape[0] * nt
    for t in prange(ntot):
        c, x0, y0, x1, y1 = _tile(t, nt, tiles_x, width, height)
        npix = (x1 - x0) * (y1 - y0)
        T = np.ones(_TS * _TS, np.float32)
        done = np.zeros(_TS * _TS, np.bool_)
        # the tile's sums stay in local buffers while it blends (written out once at the end)
        acc = np.zeros((_TS * _TS, D), np.float32)
        acc_z = np.zeros(_TS * _TS, np.float32)
        last = np.zeros(_TS * _TS, np.int32)
        ndone = 0
        start = offsets[t]
        end = offsets[t + 1]
        for k in range(start, end):
            g = ids[k]
            mx = means2d[c, g, 0]
            my = means2d[c, g, 1]
            ca = conics[c, g, 0]
            cb = conics[c, g, 1]
            cc = conics[c, g, 2]
            o = opac[c, g]
            z = depths[c, g]
            smax = _smax(o)
            xa, xb = _box(mx, _F(radii[c, g, 0]), x0, x1)
            ya, yb = _box(my, _F(radii[c, g, 1]), y0, y1)
            col = colors[g]
            for py in range(ya, yb):
                dy = my - (_F(py) + _HALF)
                xs, xe = _span(dy, ca, cb, cc, smax, mx, xa, xb)
                for px in range(xs, xe):
                    i = (py - y0) * _TS + (px - x0)
                    if done[i]:
                        continue
                    dx = mx - (_F(px) + _HALF)
                    sigma = _HALF * (ca * dx * dx + cc * dy * dy) + cb * dx * dy
                    if sigma < _ZERO or sigma > smax:
                        continue
                    alpha = min(_AMAX, o * math.exp(-sigma))
                    if alpha < _ATHR:
                        continue
                    nT = T[i] * (_ONE - alpha)
                    if nT <= _TEPS:
                        done[i] = True
                        ndone += 1
                        continue
                    w = alpha * T[i]
                    for d in range(D):
                        acc[i, d] += w * col[d]
                    acc_z[i] += w * z
                    T[i] = nT
                    last[i] = k - start + 1
            if ndone == npix:
                break
        for py in range(y0, y1):
            for px in range(x0, x1):
                i = (py - y0) * _TS + (px - x0)
                out_T[c, py, px] = T[i]
                out_dep[c, py, px] = acc_z[i]
                out_last[c, py, px] = last[i]
                for d in range(D):
                    out_col[c, py, px, d] = acc[i, d]


@_jit(parallel=True)
def raster_bwd(means2d, conics, opac, colors, depths, radii, offsets, ids, width, height, tiles_x, tiles_y,
               out_T, out_last, g_col, g_dep, g_T,
               b_means2d, b_conics, b_opac, b_colors, b_depths):
    """Back-to-front analytic gradients. g_* are the output gradients (shapes of the forward
    outputs); b_* are per-thread buffers with a leading thread axis, summed by the caller:
    b_means2d (P,C,N,2), b_conics (P,C,N,3), b_opac (P,C,N), b_colors (P,N,D), b_depths (P,C,N)."""
    D = colors.shape[1]
    nt = tiles_x * tiles_y
    ntot = out_T.shape[0] * nt
    for t in prange(ntot):
        tid = numba.get_thread_id()
        c, x0, y0, x1, y1 = _tile(t, nt, tiles_x, width, height)
        start = offsets[t]
        T = np.ones(_TS * _TS, np.float32)
        last = np.zeros(_TS * _TS, np.int64)
        GS = np.zeros(_TS * _TS, np.float32)  # sum_d G_d * (blended value behind the current Gaussian)
        R0 = np.zeros(_TS * _TS, np.float32)  # dL/dT_final * T_final
        Gl = np.zeros((_TS * _TS, D), np.float32)  # the tile's output gradients, local
        Gz = np.zeros(_TS * _TS, np.float32)
        maxlast = 0
        for py in range(y0, y1):
            for px in range(x0, x1):
                i = (py - y0) * _TS + (px - x0)
                T[i] = out_T[c, py, px]
                last[i] = out_last[c, py, px]
                R0[i] = g_T[c, py, px] * T[i]
                maxlast = max(maxlast, last[i])
                Gz[i] = g_dep[c, py, px]
                for d in range(D):
                    Gl[i, d] = g_col[c, py, px, d]
        for j in range(maxlast - 1, -1, -1):
            k = start + j
            g = ids[k]
            mx = means2d[c, g, 0]
            my = means2d[c, g, 1]
            ca = conics[c, g, 0]
            cb = conics[c, g, 1]
            cc = conics[c, g, 2]
            o = opac[c, g]
            z = depths[c, g]
            smax = _smax(o)
            xa, xb = _box(mx, _F(radii[c, g, 0]), x0, x1)
            ya, yb = _box(my, _F(radii[c, g, 1]), y0, y1)
            col = colors[g]
            bcol = b_colors[tid, g]
            gmx = _ZERO
            gmy = _ZERO
            ga = _ZERO
            gb = _ZERO
            gc = _ZERO
            go = _ZERO
            gz = _ZERO
            for py in range(ya, yb):
                dy = my - (_F(py) + _HALF)
                xs, xe = _span(dy, ca, cb, cc, smax, mx, xa, xb)
                for px in range(xs, xe):
                    i = (py - y0) * _TS + (px - x0)
                    if j >= last[i]:
                        continue
                    dx = mx - (_F(px) + _HALF)
                    sigma = _HALF * (ca * dx * dx + cc * dy * dy) + cb * dx * dy
                    if sigma < _ZERO or sigma > smax:
                        continue
                    vis = math.exp(-sigma)
                    raw = o * vis
                    alpha = min(_AMAX, raw)
                    if alpha < _ATHR:
                        continue
                    one_m = _ONE - alpha
                    tb = T[i] / one_m
                    w = alpha * tb
                    gd = Gz[i]
                    gdotc = gd * z
                    for d in range(D):
                        bcol[d] += w * Gl[i, d]
                        gdotc += Gl[i, d] * col[d]
                    gz += w * gd
                    dl_da = tb * gdotc - (GS[i] + R0[i]) / one_m
                    GS[i] += w * gdotc
                    T[i] = tb
                    if raw <= _AMAX:  # the clamp passes no gradient above 0.999
                        go += vis * dl_da
                        dl_ds = -raw * dl_da
                        ga += _HALF * dx * dx * dl_ds
                        gb += dx * dy * dl_ds
                        gc += _HALF * dy * dy * dl_ds
                        gmx += dl_ds * (ca * dx + cb * dy)
                        gmy += dl_ds * (cc * dy + cb * dx)
            b_means2d[tid, c, g, 0] += gmx
            b_means2d[tid, c, g, 1] += gmy
            b_conics[tid, c, g, 0] += ga
            b_conics[tid, c, g, 1] += gb
            b_conics[tid, c, g, 2] += gc
            b_opac[tid, c, g] += go
            b_depths[tid, c, g] += gz


@_jit(parallel=True)
def raster_weighted_sums(means2d, conics, opac, radii, offsets, ids, width, height, tiles_x, tiles_y,
                         target, pair_sums):
    """Learning-free lifting in one front-to-back pass: for every (tile, Gaussian) entry k of the
    tile lists, pair_sums[k] (n_isect, F), zeroed by the caller, receives sum over that tile's
    pixels of w * target[c, py, px] (target (C,H,W,F)), w being the Gaussian's blending weight there.
    The pixels and weights are raster_fwd's: same boxes, thresholds and early stop. One slot per
    entry (not per thread) keeps the result independent of the thread count and scheduling; the
    caller sums the slots per Gaussian (:func:`sum_pairs`)."""
    F = target.shape[3]
    nt = tiles_x * tiles_y
    ntot = target.shape[0] * nt
    for t in prange(ntot):
        c, x0, y0, x1, y1 = _tile(t, nt, tiles_x, width, height)
        npix = (x1 - x0) * (y1 - y0)
        T = np.ones(_TS * _TS, np.float32)
        done = np.zeros(_TS * _TS, np.bool_)
        ndone = 0
        for k in range(offsets[t], offsets[t + 1]):
            g = ids[k]
            mx = means2d[c, g, 0]
            my = means2d[c, g, 1]
            ca = conics[c, g, 0]
            cb = conics[c, g, 1]
            cc = conics[c, g, 2]
            o = opac[c, g]
            smax = _smax(o)
            xa, xb = _box(mx, _F(radii[c, g, 0]), x0, x1)
            ya, yb = _box(my, _F(radii[c, g, 1]), y0, y1)
            acc = pair_sums[k]
            for py in range(ya, yb):
                dy = my - (_F(py) + _HALF)
                xs, xe = _span(dy, ca, cb, cc, smax, mx, xa, xb)
                for px in range(xs, xe):
                    i = (py - y0) * _TS + (px - x0)
                    if done[i]:
                        continue
                    dx = mx - (_F(px) + _HALF)
                    sigma = _HALF * (ca * dx * dx + cc * dy * dy) + cb * dx * dy
                    if sigma < _ZERO or sigma > smax:
                        continue
                    alpha = min(_AMAX, o * math.exp(-sigma))
                    if alpha < _ATHR:
                        continue
                    nT = T[i] * (_ONE - alpha)
                    if nT <= _TEPS:
                        done[i] = True
                        ndone += 1
                        continue
                    w = alpha * T[i]
                    row = target[c, py, px]
                    for f in range(F):
                        acc[f] += w * row[f]
                    T[i] = nT
            if ndone == npix:
                break


@_jit(parallel=True)
def sum_pairs(ids, pair_sums, out):
    """out[g] += sum of pair_sums[k] over the entries k with ids[k] == g, in list order (a fixed
    order, so the result does not depend on the threads); parallel over channel blocks."""
    F = pair_sums.shape[1]
    nb = (F + 31) // 32
    for b in prange(nb):
        f0 = b * 32
        f1 = min(f0 + 32, F)
        for k in range(ids.shape[0]):
            g = ids[k]
            for f in range(f0, f1):
                out[g, f] += pair_sums[k, f]
