"""Numba kernel of the fit's image loss: value and gradient in one pass (see :mod:`.losses`).

The torch version of the same loss (:func:`.losses.image_loss_torch`) spends as long in per-pixel
ops and their autograd as the rasteriser spends blending (about 40 ms a step each on the 2-core
VM): L1, SSIM's five blurred maps and their backward convolutions, the compositing, depth and
alpha terms. Here each of those is a loop over the crop's pixels and the gradient is written by
hand, the way fused-ssim (Mallick et al., "Taming 3DGS") differentiates SSIM:

    S = A1 A2 / (B1 B2),  A1 = 2 mx my + c1, A2 = 2 sxy + c2, B1 = mx^2 + my^2 + c1, B2 = sxx + syy + c2

with mx = G*X, sxx = G*X^2 - mx^2, sxy = G*XY - mx my (G the 11-tap sigma-1.5 Gaussian, borders
replicated). As functions of (mx, G*X^2, G*XY):

    dS/dmx = 2 my (A2 - A1) / (B1 B2) - 2 mx S (1/B1 - 1/B2),  dS/d(G*X^2) = -S / B2,
    dS/d(G*XY) = 2 A1 / (B1 B2)

and dL/dX = G^T*(q dS/dmx) + 2 X G^T*(q dS/dG*X^2) + Y G^T*(q dS/dG*XY), q = dL/dS. G^T, the
adjoint of replicate-padded blurring, equals G away from the borders; the two edge rows and
columns also collect the weights that the padding folded onto them.

Layout: images (H, W, 3) and maps (H, W) float32; blurs work on channel planes (P, H, W).
"""

from __future__ import annotations

import numpy as np
from numba import prange

from ..splat._numba_kernels import _jit

_F = np.float32
#: SSIM's window: 11 taps, sigma 1.5 (as :func:`.losses.gauss_window`), and its half-width.
_R = 5


def gauss_taps() -> np.ndarray:
    x = np.arange(2 * _R + 1, dtype=np.float64) - _R
    g = np.exp(-(x * x) / (2 * 1.5 * 1.5))
    return (g / g.sum()).astype(np.float32)


_TAPS = gauss_taps()


@_jit(inline="always")
def _clamp(i, n):
    return min(max(i, 0), n - 1)


@_jit(inline="always")
def _edge_coef(w, i, j, n):
    """Weight with which source index i reaches output index j under the transposed blur
    (sum of the taps k with clamp(i + k - R) == j)."""
    c = _F(0.0)
    for k in range(2 * _R + 1):
        if _clamp(i + k - _R, n) == j:
            c += w[k]
    return c


@_jit(parallel=True)
def blur_h(src, dst, w):
    """dst[p, y, x] = sum_d w[d + R] src[p, y, clamp(x + d)]: along the rows, borders replicated."""
    P, H, W = src.shape
    for t in prange(P * H):
        p = t // H
        y = t - p * H
        s = src[p, y]
        o = dst[p, y]
        o[:] = 0
        for x in range(min(_R, W)):  # left border, clamped
            for k in range(2 * _R + 1):
                o[x] += w[k] * s[_clamp(x + k - _R, W)]
        for x in range(max(min(_R, W), W - _R), W):  # right border
            for k in range(2 * _R + 1):
                o[x] += w[k] * s[_clamp(x + k - _R, W)]
        oi = o[_R:]
        for k in range(2 * _R + 1):  # interior; non-negative indices into views, so that LLVM vectorises
            wk = w[k]
            sk = s[k:]
            for x in range(W - 2 * _R):
                oi[x] += wk * sk[x]


@_jit(parallel=True)
def blur_h_T(src, dst, w):
    """Adjoint of :func:`blur_h` (same window, symmetric): dst = G^T src along the rows."""
    P, H, W = src.shape
    for t in prange(P * H):
        p = t // H
        y = t - p * H
        s = src[p, y]
        o = dst[p, y]
        o[:] = 0
        for k in range(2 * _R + 1):  # unclamped targets 1..W-2: o[j] += w[k] s[j + d], d = R - k
            wk = w[k]
            d = _R - k
            j0, j1 = max(1, -d), min(W - 1, W - d)
            if j1 > j0:
                oj = o[j0:j1]
                sj = s[j0 + d:j1 + d]
                for x in range(j1 - j0):
                    oj[x] += wk * sj[x]
        for j in (0, W - 1):  # the edges also collect what the padding folded onto them (W = 1: both 0)
            lo, hi = max(0, j - _R), min(W, j + _R + 1)
            acc = _F(0.0)
            for i in range(lo, hi):
                acc += _edge_coef(w, i, j, W) * s[i]
            o[j] = acc


@_jit(parallel=True)
def blur_v(src, dst, w):
    """dst[p, y, x] = sum_d w[d + R] src[p, clamp(y + d), x]: along the columns, borders replicated."""
    P, H, W = src.shape
    for t in prange(P * H):
        p = t // H
        y = t - p * H
        o = dst[p, y]
        o[:] = 0
        for k in range(2 * _R + 1):
            s = src[p, _clamp(y + k - _R, H)]
            wk = w[k]
            for x in range(W):
                o[x] += wk * s[x]


@_jit(parallel=True)
def blur_v_T(src, dst, w):
    """Adjoint of :func:`blur_v`."""
    P, H, W = src.shape
    for t in prange(P * H):
        p = t // H
        j = t - p * H
        o = dst[p, j]
        o[:] = 0
        for i in range(max(0, j - _R), min(H, j + _R + 1)):
            c = _edge_coef(w, i, j, H)
            if c != 0:
                s = src[p, i]
                for x in range(W):
                    o[x] += c * s[x]


@_jit()
def blur(src, tmp, dst, w):
    blur_h(src, tmp, w)
    blur_v(tmp, dst, w)


@_jit()
def blur_T(src, tmp, dst, w):
    blur_v_T(src, tmp, w)
    blur_h_T(tmp, dst, w)


@_jit()
def _sign(v):
    return _F(1.0) if v > 0 else (_F(-1.0) if v < 0 else _F(0.0))


@_jit(parallel=True)
def image_loss(col, alp, dep, gt, m, band, bg, dgt, w, ssim_weight, depth_weight, alpha_weight, extent,
               g_col, g_alp, g_dep, g_bg):
    """The loss of :func:`.losses.image_loss_torch` and its gradients.

    col/gt (H,W,3), alp/dep/m/dgt (H,W); band (H,W) and bg (H,W,3), or zero-row arrays when absent;
    w the blur taps. Writes g_col (H,W,3), g_alp, g_dep (H,W) and g_bg (H,W,3) (untouched without
    bg). Returns (loss, sum of squared clamped error over the mask's pixels and channels, mask sum).
    Parallel over rows; the sums are float64 reductions."""
    H, W = m.shape
    has_band = band.shape[0] == H
    has_bg = bg.shape[0] == H
    one = _F(1.0)
    two = _F(2.0)
    pred = np.empty((3, H, W), np.float32)
    r = np.empty((H, W), np.float32)
    rsum = 0.0
    msum = 0.0
    sq = 0.0
    dvs = 0.0
    for y in prange(H):
        for x in range(W):
            mv = m[y, x]
            rv = mv + (band[y, x] if has_band else _F(0.0))
            r[y, x] = rv
            rsum += rv
            msum += mv
            if dgt[y, x] > 0:
                dvs += mv
            for c in range(3):
                v = col[y, x, c]
                if has_bg:
                    v += (one - alp[y, x]) * bg[y, x, c]
                pred[c, y, x] = v
                e = min(max(v, _F(0.0)), one) - gt[y, x, c]
                sq += mv * e * e
    rsum = max(rsum, 1.0)
    use_ssim = ssim_weight > 0
    # L1 on the compared pixels; X = pred r, Y = gt r and the products SSIM blurs (planes 0-2, 3-5, ...)
    gpred = np.empty((3, H, W), np.float32)
    maps = np.empty((15 if use_ssim else 0, H, W), np.float32)
    back = np.empty((0, H, W), np.float32)  # G^T of the SSIM gradient maps, when use_ssim
    k1 = _F((1.0 - ssim_weight) / (3.0 * rsum))
    l1 = 0.0
    for y in prange(H):
        for x in range(W):
            rv = r[y, x]
            for c in range(3):
                p = pred[c, y, x]
                t = gt[y, x, c]
                d = p - t
                l1 += abs(d) * rv
                gpred[c, y, x] = k1 * _sign(d) * rv
                if use_ssim:
                    X = p * rv
                    Y = t * rv
                    maps[c, y, x] = X
                    maps[3 + c, y, x] = Y
                    maps[6 + c, y, x] = X * X
                    maps[9 + c, y, x] = Y * Y
                    maps[12 + c, y, x] = X * Y
    loss = (1.0 - ssim_weight) * l1 / (3.0 * rsum)
    if use_ssim:
        tmp = np.empty_like(maps)
        mu = np.empty_like(maps)
        blur(maps, tmp, mu, w)
        c1, c2 = _F(0.01 ** 2), _F(0.03 ** 2)
        q0 = -ssim_weight / (3.0 * rsum)
        grads = np.empty((9, H, W), np.float32)  # q dS/dmx, q dS/dG*X^2, q dS/dG*XY per channel
        ls = 0.0
        for y in prange(H):
            for x in range(W):
                rv = r[y, x]
                q = _F(q0 * rv)
                for c in range(3):
                    mx, my = mu[c, y, x], mu[3 + c, y, x]
                    sxx = mu[6 + c, y, x] - mx * mx
                    syy = mu[9 + c, y, x] - my * my
                    sxy = mu[12 + c, y, x] - mx * my
                    A1 = two * mx * my + c1
                    A2 = two * sxy + c2
                    B1 = mx * mx + my * my + c1
                    B2 = sxx + syy + c2
                    inv = one / (B1 * B2)
                    S = A1 * A2 * inv
                    ls += (1.0 - S) * rv
                    grads[c, y, x] = q * (two * my * (A2 - A1) * inv - two * mx * S * (one / B1 - one / B2))
                    grads[3 + c, y, x] = q * (-S / B2)
                    grads[6 + c, y, x] = q * (two * A1 * inv)
        loss += ssim_weight * ls / (3.0 * rsum)
        back = np.empty_like(grads)
        tmp2 = np.empty_like(grads)
        blur_T(grads, tmp2, back, w)
    # gradients through the compositing pred = col + (1 - alpha) bg; the depth and alpha terms
    kd = depth_weight / (max(dvs, 1.0) * extent) if depth_weight > 0 and dvs > 0 else 0.0
    ka = alpha_weight / (H * W) if alpha_weight > 0 else 0.0
    dl = 0.0
    al = 0.0
    for y in prange(H):
        for x in range(W):
            rv = r[y, x]
            ga = _F(0.0)
            for c in range(3):
                g = gpred[c, y, x]
                if use_ssim:
                    g += rv * (back[c, y, x] + two * maps[c, y, x] * back[3 + c, y, x] + maps[3 + c, y, x] * back[6 + c, y, x])
                g_col[y, x, c] = g
                if has_bg:
                    ga -= g * bg[y, x, c]
                    g_bg[y, x, c] = g * (one - alp[y, x])
            mv = m[y, x]
            gd = _F(0.0)
            if kd > 0 and dgt[y, x] > 0 and mv != 0:
                d = dep[y, x] - dgt[y, x]
                dl += abs(d) * mv
                gd = _F(kd) * _sign(d) * mv
            g_dep[y, x] = gd
            if ka > 0:
                keep = (one - band[y, x]) if has_band else one
                d = alp[y, x] - mv
                al += abs(d) * keep
                ga += _F(ka) * _sign(d) * keep
            g_alp[y, x] = ga
    return loss + kd * dl + ka * al, sq, msum
