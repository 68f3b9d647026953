"""Numba kernels of the fit's per-Gaussian graph: the extrinsic correction's rigid move and the
colour model, forward and analytic backward (see :mod:`.appearance`).

Per Gaussian, with the move (R, t, qa = quaternion of R), the camera centre c and the light
direction L_E in E (shared by all Gaussians):

    m' = R m + t,  q' = qa * q (Hamilton),  d = (m' - c) / |m' - c|
    base = 0.5 + C0 sh0                                          (shading 'none')
    n = sign-flipped (R n0) / |R n0| to face the camera;  ndl = n . L_E
    base = base (ambient + diffuse max(0, ndl))                  ('lambert', 'phong')
    base += sigmoid(s0) max(1e-6, min(1, n . h))^exp(s1) [ndl > 0],  h = (L_E - d) / |L_E - d|   ('phong')
    base += sum_j Y_j(d) rest_j                                  (SH degree 1: Y = C1 (-d_y, d_z, -d_x))
    colour = max(base, 0)

the same as :func:`.appearance.moved_params` followed by :func:`.appearance.rgb_of`, whose torch ops
and autograd cost as much as the rasteriser's forward pass at 18k Gaussians on the 2-core VM (about 25 ms a
step). The backward writes each Gaussian's share of the shared gradients (R, t, qa, L_E,
ambient, diffuse) into a row of ``shared`` (N, 21); the caller sums them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from ..splat._numba_kernels import _jit

_F = np.float32
C0 = _F(0.28209479177387814)
C1 = _F(0.4886025119029199)
#: columns of the ``shared`` buffer: R (9, row-major), t (3), qa (4), L_E (3), ambient, diffuse
SHARED_COLS = 21


@_jit(inline="always")
def _norm3(x, y, z, floor):
    return max(_F(math.sqrt(x * x + y * y + z * z)), _F(floor))


@_jit(inline="always")
def _facing_normal(normals, i, R, dx, dy, dz, L_E):
    """(R n0, |R n0|, the sign that makes it face the camera, the unit facing normal, n . L_E) of
    Gaussian i, for the unit view direction d."""
    n0x, n0y, n0z = normals[i, 0], normals[i, 1], normals[i, 2]
    nvx = R[0, 0] * n0x + R[0, 1] * n0y + R[0, 2] * n0z
    nvy = R[1, 0] * n0x + R[1, 1] * n0y + R[1, 2] * n0z
    nvz = R[2, 0] * n0x + R[2, 1] * n0y + R[2, 2] * n0z
    nn = _norm3(nvx, nvy, nvz, 1e-8)
    s = _F(-1.0) if (nvx * dx + nvy * dy + nvz * dz) / nn >= 0 else _F(1.0)
    nfx, nfy, nfz = s * nvx / nn, s * nvy / nn, s * nvz / nn
    return nvx, nvy, nvz, nn, s, nfx, nfy, nfz, nfx * L_E[0] + nfy * L_E[1] + nfz * L_E[2]


@_jit(parallel=True)
def colour_fwd(means, quats, normals, sh0, rest, spec, R, t, qa, centre, L_E, ambient, diffuse, mode,
               out_means, out_quats, out_col):
    """mode 0 'none', 1 'lambert', 2 'phong'; rest (N, 0 or 3, 3); normals/spec unused below 1/2."""
    N = means.shape[0]
    nr = rest.shape[1]
    for i in prange(N):
        mx = R[0, 0] * means[i, 0] + R[0, 1] * means[i, 1] + R[0, 2] * means[i, 2] + t[0]
        my = R[1, 0] * means[i, 0] + R[1, 1] * means[i, 1] + R[1, 2] * means[i, 2] + t[1]
        mz = R[2, 0] * means[i, 0] + R[2, 1] * means[i, 1] + R[2, 2] * means[i, 2] + t[2]
        out_means[i, 0] = mx
        out_means[i, 1] = my
        out_means[i, 2] = mz
        aw, ax, ay, az = qa[0], qa[1], qa[2], qa[3]
        bw, bx, by, bz = quats[i, 0], quats[i, 1], quats[i, 2], quats[i, 3]
        out_quats[i, 0] = aw * bw - ax * bx - ay * by - az * bz
        out_quats[i, 1] = aw * bx + ax * bw + ay * bz - az * by
        out_quats[i, 2] = aw * by - ax * bz + ay * bw + az * bx
        out_quats[i, 3] = aw * bz + ax * by - ay * bx + az * bw
        dx, dy, dz = mx - centre[0], my - centre[1], mz - centre[2]
        dn = _norm3(dx, dy, dz, 1e-12)
        dx, dy, dz = dx / dn, dy / dn, dz / dn
        lam = _F(1.0)
        hl = _F(0.0)
        if mode >= 1:
            _, _, _, _, _, nfx, nfy, nfz, ndl = _facing_normal(normals, i, R, dx, dy, dz, L_E)
            lam = ambient + diffuse * max(ndl, _F(0.0))
            if mode == 2 and ndl > 0:
                hx, hy, hz = L_E[0] - dx, L_E[1] - dy, L_E[2] - dz
                hn = _norm3(hx, hy, hz, 1e-8)
                ndh = min(max((nfx * hx + nfy * hy + nfz * hz) / hn, _F(1e-6)), _F(1.0))
                sg = _F(1.0) / (_F(1.0) + _F(math.exp(-spec[i, 0])))
                hl = sg * _F(math.exp(_F(math.exp(spec[i, 1])) * _F(math.log(ndh))))
        for c in range(3):
            b = (_F(0.5) + C0 * sh0[i, c]) * lam + hl
            if nr == 3:
                b += -C1 * dy * rest[i, 0, c] + C1 * dz * rest[i, 1, c] - C1 * dx * rest[i, 2, c]
            out_col[i, c] = max(b, _F(0.0))


@_jit(parallel=True)
def colour_bwd(means, quats, normals, sh0, rest, spec, R, t, qa, centre, L_E, ambient, diffuse, mode,
               g_means_out, g_quats_out, g_col,
               g_means, g_quats, g_normals, g_sh0, g_rest, g_spec, shared):
    """Gradients of :func:`colour_fwd`: per-Gaussian ones into g_*, the shared ones' per-Gaussian
    terms into ``shared`` (N, SHARED_COLS)."""
    N = means.shape[0]
    nr = rest.shape[1]
    zero = _F(0.0)
    for i in prange(N):
        m0x, m0y, m0z = means[i, 0], means[i, 1], means[i, 2]
        mx = R[0, 0] * m0x + R[0, 1] * m0y + R[0, 2] * m0z + t[0]
        my = R[1, 0] * m0x + R[1, 1] * m0y + R[1, 2] * m0z + t[1]
        mz = R[2, 0] * m0x + R[2, 1] * m0y + R[2, 2] * m0z + t[2]
        ex, ey, ez = mx - centre[0], my - centre[1], mz - centre[2]
        dn = _norm3(ex, ey, ez, 1e-12)
        dx, dy, dz = ex / dn, ey / dn, ez / dn
        # recompute the colour's terms
        lam = _F(1.0)
        ndl = zero
        hl = zero
        nvx = nvy = nvz = nn = s = nfx = nfy = nfz = zero
        hx = hy = hz = hn = ndh_raw = ndh = sg = k = pw = zero
        spec_on = False
        if mode >= 1:
            nvx, nvy, nvz, nn, s, nfx, nfy, nfz, ndl = _facing_normal(normals, i, R, dx, dy, dz, L_E)
            lam = ambient + diffuse * max(ndl, zero)
            if mode == 2 and ndl > 0:
                spec_on = True
                hx, hy, hz = L_E[0] - dx, L_E[1] - dy, L_E[2] - dz
                hn = _norm3(hx, hy, hz, 1e-8)
                ndh_raw = (nfx * hx + nfy * hy + nfz * hz) / hn
                ndh = min(max(ndh_raw, _F(1e-6)), _F(1.0))
                sg = _F(1.0) / (_F(1.0) + _F(math.exp(-spec[i, 0])))
                k = _F(math.exp(spec[i, 1]))
                pw = _F(math.exp(k * _F(math.log(ndh))))
                hl = sg * pw
        # colour = max(base, 0)
        gdx = gdy = gdz = zero  # dL/d(unit view direction)
        g_lam = zero
        g_hl = zero
        for c in range(3):
            b0 = _F(0.5) + C0 * sh0[i, c]
            b = b0 * lam + hl
            if nr == 3:
                b += -C1 * dy * rest[i, 0, c] + C1 * dz * rest[i, 1, c] - C1 * dx * rest[i, 2, c]
            gb = g_col[i, c] if b >= 0 else zero
            g_sh0[i, c] = C0 * lam * gb
            g_lam += b0 * gb
            g_hl += gb
            if nr == 3:
                g_rest[i, 0, c] = -C1 * dy * gb
                g_rest[i, 1, c] = C1 * dz * gb
                g_rest[i, 2, c] = -C1 * dx * gb
                gdy += -C1 * rest[i, 0, c] * gb
                gdz += C1 * rest[i, 1, c] * gb
                gdx += -C1 * rest[i, 2, c] * gb
        gLx = gLy = gLz = zero
        g_amb = g_dif = zero
        if mode >= 1:
            g_amb = g_lam
            g_dif = g_lam * max(ndl, zero)
            g_ndl = g_lam * diffuse if ndl >= 0 else zero
            gnfx, gnfy, gnfz = g_ndl * L_E[0], g_ndl * L_E[1], g_ndl * L_E[2]
            gLx, gLy, gLz = g_ndl * nfx, g_ndl * nfy, g_ndl * nfz
            g_s0 = g_s1 = zero
            if spec_on:
                g_s0 = g_hl * pw * sg * (_F(1.0) - sg)
                g_s1 = g_hl * sg * pw * _F(math.log(ndh)) * k
                g_raw = g_hl * sg * k * pw / ndh if (ndh_raw >= _F(1e-6) and ndh_raw <= _F(1.0)) else zero
                hhx, hhy, hhz = hx / hn, hy / hn, hz / hn
                gnfx += g_raw * hhx
                gnfy += g_raw * hhy
                gnfz += g_raw * hhz
                ghx, ghy, ghz = g_raw * nfx, g_raw * nfy, g_raw * nfz  # dL/d(unit half vector)
                dot = hhx * ghx + hhy * ghy + hhz * ghz
                ghx, ghy, ghz = (ghx - hhx * dot) / hn, (ghy - hhy * dot) / hn, (ghz - hhz * dot) / hn
                gLx += ghx
                gLy += ghy
                gLz += ghz
                gdx -= ghx
                gdy -= ghy
                gdz -= ghz
            if mode == 2:
                g_spec[i, 0] = g_s0
                g_spec[i, 1] = g_s1
            # n_f = s n_v / |n_v|
            gnx, gny, gnz = s * gnfx, s * gnfy, s * gnfz
            ux, uy, uz = nvx / nn, nvy / nn, nvz / nn
            dot = ux * gnx + uy * gny + uz * gnz
            gvx, gvy, gvz = (gnx - ux * dot) / nn, (gny - uy * dot) / nn, (gnz - uz * dot) / nn
            n0x, n0y, n0z = normals[i, 0], normals[i, 1], normals[i, 2]
            g_normals[i, 0] = R[0, 0] * gvx + R[1, 0] * gvy + R[2, 0] * gvz
            g_normals[i, 1] = R[0, 1] * gvx + R[1, 1] * gvy + R[2, 1] * gvz
            g_normals[i, 2] = R[0, 2] * gvx + R[1, 2] * gvy + R[2, 2] * gvz
            shared[i, 0] = gvx * n0x
            shared[i, 1] = gvx * n0y
            shared[i, 2] = gvx * n0z
            shared[i, 3] = gvy * n0x
            shared[i, 4] = gvy * n0y
            shared[i, 5] = gvy * n0z
            shared[i, 6] = gvz * n0x
            shared[i, 7] = gvz * n0y
            shared[i, 8] = gvz * n0z
        else:
            for j in range(9):
                shared[i, j] = zero
        # d = (m' - c) / |m' - c|
        dot = dx * gdx + dy * gdy + dz * gdz
        gmx = g_means_out[i, 0] + (gdx - dx * dot) / dn
        gmy = g_means_out[i, 1] + (gdy - dy * dot) / dn
        gmz = g_means_out[i, 2] + (gdz - dz * dot) / dn
        g_means[i, 0] = R[0, 0] * gmx + R[1, 0] * gmy + R[2, 0] * gmz
        g_means[i, 1] = R[0, 1] * gmx + R[1, 1] * gmy + R[2, 1] * gmz
        g_means[i, 2] = R[0, 2] * gmx + R[1, 2] * gmy + R[2, 2] * gmz
        shared[i, 0] += gmx * m0x
        shared[i, 1] += gmx * m0y
        shared[i, 2] += gmx * m0z
        shared[i, 3] += gmy * m0x
        shared[i, 4] += gmy * m0y
        shared[i, 5] += gmy * m0z
        shared[i, 6] += gmz * m0x
        shared[i, 7] += gmz * m0y
        shared[i, 8] += gmz * m0z
        shared[i, 9] = gmx
        shared[i, 10] = gmy
        shared[i, 11] = gmz
        # q' = qa * q
        aw, ax, ay, az = qa[0], qa[1], qa[2], qa[3]
        bw, bx, by, bz = quats[i, 0], quats[i, 1], quats[i, 2], quats[i, 3]
        pw_, px, py, pz = g_quats_out[i, 0], g_quats_out[i, 1], g_quats_out[i, 2], g_quats_out[i, 3]
        g_quats[i, 0] = aw * pw_ + ax * px + ay * py + az * pz
        g_quats[i, 1] = -ax * pw_ + aw * px + az * py - ay * pz
        g_quats[i, 2] = -ay * pw_ - az * px + aw * py + ax * pz
        g_quats[i, 3] = -az * pw_ + ay * px - ax * py + aw * pz
        shared[i, 12] = bw * pw_ + bx * px + by * py + bz * pz
        shared[i, 13] = -bx * pw_ + bw * px - bz * py + by * pz
        shared[i, 14] = -by * pw_ + bz * px + bw * py - bx * pz
        shared[i, 15] = -bz * pw_ - by * px + bx * py + bw * pz
        shared[i, 16] = gLx
        shared[i, 17] = gLy
        shared[i, 18] = gLz
        shared[i, 19] = g_amb
        shared[i, 20] = g_dif
