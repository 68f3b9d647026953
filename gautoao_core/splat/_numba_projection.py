"""Numba EWA projection (forward + analytic backward) for the ``cpu`` backend.

Same conventions and culling as :func:`gautoao_core.splat.projection.project` (gsplat 1.5
"classic"), computed in float64 internally. One parallel loop over Gaussians each way (cameras
inside), so the backward needs no per-thread buffers. Cached on disk like the raster kernels.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from ._numba_kernels import _jit
from .projection import ALPHA_THRESHOLD, MAX_EXTEND


@_jit(inline="always")
def _rotmat(qw, qx, qy, qz):
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    n = max(n, 1e-12)
    w, x, y, z = qw / n, qx / n, qy / n, qz / n
    R = np.empty((3, 3))
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - w * z)
    R[0, 2] = 2 * (x * z + w * y)
    R[1, 0] = 2 * (x * y + w * z)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - w * x)
    R[2, 0] = 2 * (x * z - w * y)
    R[2, 1] = 2 * (y * z + w * x)
    R[2, 2] = 1 - 2 * (x * x + y * y)
    return R, w, x, y, z, n


@_jit(parallel=True)
def project_fwd(means, quats, scales, opac, viewmats, Ks, width, height, near, far, eps2d, tile,
                means2d, conics, depths, radii, rects):
    """Outputs (preallocated): means2d (C,N,2), conics (C,N,3), depths (C,N) float32; radii
    (C,N,2), rects (C,N,4) int32 (zeros when culled)."""
    C = viewmats.shape[0]
    N = means.shape[0]
    tw = (width + tile - 1) // tile
    th = (height + tile - 1) // tile
    for g in prange(N):
        Rq, _, _, _, _, _ = _rotmat(quats[g, 0], quats[g, 1], quats[g, 2], quats[g, 3])
        M = np.empty((3, 3))
        for j in range(3):
            for k in range(3):
                M[j, k] = Rq[j, k] * scales[g, k]
        o = opac[g]
        for c in range(C):
            V = viewmats[c]
            px = V[0, 0] * means[g, 0] + V[0, 1] * means[g, 1] + V[0, 2] * means[g, 2] + V[0, 3]
            py = V[1, 0] * means[g, 0] + V[1, 1] * means[g, 1] + V[1, 2] * means[g, 2] + V[1, 3]
            pz = V[2, 0] * means[g, 0] + V[2, 1] * means[g, 1] + V[2, 2] * means[g, 2] + V[2, 3]
            depths[c, g] = pz
            for i in range(2):
                radii[c, g, i] = 0
            for i in range(4):
                rects[c, g, i] = 0
            if not (pz >= near and pz <= far):
                continue
            fx, fy, cx, cy = Ks[c, 0, 0], Ks[c, 1, 1], Ks[c, 0, 2], Ks[c, 1, 2]
            rz = 1.0 / pz
            u = px * rz
            v = py * rz
            lxp = (width - cx) / fx + 0.3 * (0.5 * width / fx)
            lxn = cx / fx + 0.3 * (0.5 * width / fx)
            lyp = (height - cy) / fy + 0.3 * (0.5 * height / fy)
            lyn = cy / fy + 0.3 * (0.5 * height / fy)
            uc = max(min(u, lxp), -lxn)
            vc = max(min(v, lyp), -lyn)
            j00, j02 = fx * rz, -fx * uc * rz
            j11, j12 = fy * rz, -fy * vc * rz
            a = eps2d
            b = 0.0
            cc = eps2d
            for k in range(3):
                A0 = 0.0
                A1 = 0.0
                for j in range(3):
                    A0 += (j00 * V[0, j] + j02 * V[2, j]) * M[j, k]
                    A1 += (j11 * V[1, j] + j12 * V[2, j]) * M[j, k]
                a += A0 * A0
                b += A0 * A1
                cc += A1 * A1
            det = a * cc - b * b
            mx = fx * u + cx
            my = fy * v + cy
            means2d[c, g, 0] = mx
            means2d[c, g, 1] = my
            if not det > 0:
                continue
            conics[c, g, 0] = cc / det
            conics[c, g, 1] = -b / det
            conics[c, g, 2] = a / det
            if o < ALPHA_THRESHOLD:
                continue
            ext = min(MAX_EXTEND, math.sqrt(2.0 * math.log(max(o, ALPHA_THRESHOLD) / ALPHA_THRESHOLD)))
            # radii from the float32 covariance, like the torch projection, so both agree exactly
            rx = math.ceil(np.float32(ext) * math.sqrt(np.float32(a)))
            ry = math.ceil(np.float32(ext) * math.sqrt(np.float32(cc)))
            if rx <= 0 and ry <= 0:
                continue
            if not (mx + rx > 0 and mx - rx < width and my + ry > 0 and my - ry < height):
                continue
            if not (math.isfinite(mx) and math.isfinite(my)):
                continue
            radii[c, g, 0] = int(rx)
            radii[c, g, 1] = int(ry)
            rects[c, g, 0] = min(max(int(math.floor((mx - rx) / tile)), 0), tw)
            rects[c, g, 1] = min(max(int(math.floor((my - ry) / tile)), 0), th)
            rects[c, g, 2] = min(max(int(math.ceil((mx + rx) / tile)), 0), tw)
            rects[c, g, 3] = min(max(int(math.ceil((my + ry) / tile)), 0), th)


@_jit(parallel=True)
def project_bwd(means, quats, scales, viewmats, Ks, width, height, near, far, eps2d,
                g_means2d, g_conics, g_depths, g_means, g_quats, g_scales):
    """Analytic vector-Jacobian product of :func:`project_fwd` (float64 inside). Writes g_means
    (N,3), g_quats (N,4), g_scales (N,3) (float32)."""
    C = viewmats.shape[0]
    N = means.shape[0]
    for g in prange(N):
        Rq, w, x, y, z, qn = _rotmat(quats[g, 0], quats[g, 1], quats[g, 2], quats[g, 3])
        M = np.empty((3, 3))
        for j in range(3):
            for k in range(3):
                M[j, k] = Rq[j, k] * scales[g, k]
        gM = np.zeros((3, 3))
        gm = np.zeros(3)
        for c in range(C):
            V = viewmats[c]
            px = V[0, 0] * means[g, 0] + V[0, 1] * means[g, 1] + V[0, 2] * means[g, 2] + V[0, 3]
            py = V[1, 0] * means[g, 0] + V[1, 1] * means[g, 1] + V[1, 2] * means[g, 2] + V[1, 3]
            pz = V[2, 0] * means[g, 0] + V[2, 1] * means[g, 1] + V[2, 2] * means[g, 2] + V[2, 3]
            gpz = float(g_depths[c, g])
            gpx = 0.0
            gpy = 0.0
            in_range = pz >= near and pz <= far
            zs = pz if in_range else 1.0
            fx, fy, cx, cy = Ks[c, 0, 0], Ks[c, 1, 1], Ks[c, 0, 2], Ks[c, 1, 2]
            rz = 1.0 / zs
            u = px * rz
            v = py * rz
            lxp = (width - cx) / fx + 0.3 * (0.5 * width / fx)
            lxn = cx / fx + 0.3 * (0.5 * width / fx)
            lyp = (height - cy) / fy + 0.3 * (0.5 * height / fy)
            lyn = cy / fy + 0.3 * (0.5 * height / fy)
            uc = max(min(u, lxp), -lxn)
            vc = max(min(v, lyp), -lyn)
            j00, j02 = fx * rz, -fx * uc * rz
            j11, j12 = fy * rz, -fy * vc * rz
            T0 = np.empty(3)
            T1 = np.empty(3)
            for j in range(3):
                T0[j] = j00 * V[0, j] + j02 * V[2, j]
                T1[j] = j11 * V[1, j] + j12 * V[2, j]
            A0 = np.zeros(3)
            A1 = np.zeros(3)
            for k in range(3):
                for j in range(3):
                    A0[k] += T0[j] * M[j, k]
                    A1[k] += T1[j] * M[j, k]
            a = eps2d + A0[0] * A0[0] + A0[1] * A0[1] + A0[2] * A0[2]
            b = A0[0] * A1[0] + A0[1] * A1[1] + A0[2] * A1[2]
            cc = eps2d + A1[0] * A1[0] + A1[1] * A1[1] + A1[2] * A1[2]
            det = a * cc - b * b
            gu = float(g_means2d[c, g, 0]) * fx
            gv = float(g_means2d[c, g, 1]) * fy
            grz = 0.0
            if in_range and det > 0:
                gca, gcb, gcc = float(g_conics[c, g, 0]), float(g_conics[c, g, 1]), float(g_conics[c, g, 2])
                d2 = det * det
                ga = (-gca * cc * cc + gcb * b * cc - gcc * b * b) / d2
                gb = (2 * gca * b * cc - gcb * (a * cc + b * b) + 2 * gcc * a * b) / d2
                gc = (-gca * b * b + gcb * a * b - gcc * a * a) / d2
                gT0 = np.zeros(3)
                gT1 = np.zeros(3)
                for k in range(3):
                    gA0 = 2 * ga * A0[k] + gb * A1[k]
                    gA1 = 2 * gc * A1[k] + gb * A0[k]
                    for j in range(3):
                        gT0[j] += gA0 * M[j, k]
                        gT1[j] += gA1 * M[j, k]
                        gM[j, k] += T0[j] * gA0 + T1[j] * gA1
                gj00 = gT0[0] * V[0, 0] + gT0[1] * V[0, 1] + gT0[2] * V[0, 2]
                gj02 = gT0[0] * V[2, 0] + gT0[1] * V[2, 1] + gT0[2] * V[2, 2]
                gj11 = gT1[0] * V[1, 0] + gT1[1] * V[1, 1] + gT1[2] * V[1, 2]
                gj12 = gT1[0] * V[2, 0] + gT1[1] * V[2, 1] + gT1[2] * V[2, 2]
                grz += fx * gj00 - fx * uc * gj02 + fy * gj11 - fy * vc * gj12
                guc = -fx * rz * gj02
                gvc = -fy * rz * gj12
                if -lxn < u < lxp:  # the clamp passes the gradient only inside its range
                    gu += guc
                if -lyn < v < lyp:
                    gv += gvc
            gpx += rz * gu
            gpy += rz * gv
            grz += px * gu + py * gv
            if in_range:
                gpz += -rz * rz * grz
            for j in range(3):
                gm[j] += V[0, j] * gpx + V[1, j] * gpy + V[2, j] * gpz
        for j in range(3):
            g_means[g, j] = gm[j]
        # M = Rq diag(s)
        gR = np.empty((3, 3))
        for k in range(3):
            s = 0.0
            for j in range(3):
                s += gM[j, k] * Rq[j, k]
                gR[j, k] = gM[j, k] * scales[g, k]
            g_scales[g, k] = s
        gw = 2 * (-z * gR[0, 1] + y * gR[0, 2] + z * gR[1, 0] - x * gR[1, 2] - y * gR[2, 0] + x * gR[2, 1])
        gx = 2 * (y * gR[0, 1] + z * gR[0, 2] + y * gR[1, 0] - 2 * x * gR[1, 1] - w * gR[1, 2]
                  + z * gR[2, 0] + w * gR[2, 1] - 2 * x * gR[2, 2])
        gy = 2 * (-2 * y * gR[0, 0] + x * gR[0, 1] + w * gR[0, 2] + x * gR[1, 0] + z * gR[1, 2]
                  - w * gR[2, 0] + z * gR[2, 1] - 2 * y * gR[2, 2])
        gz = 2 * (-2 * z * gR[0, 0] - w * gR[0, 1] + x * gR[0, 2] + w * gR[1, 0] - 2 * z * gR[1, 1]
                  + y * gR[1, 2] + x * gR[2, 0] + y * gR[2, 1])
        dot = w * gw + x * gx + y * gy + z * gz  # through the normalisation q / |q|
        g_quats[g, 0] = (gw - w * dot) / qn
        g_quats[g, 1] = (gx - x * dot) / qn
        g_quats[g, 2] = (gy - y * dot) / qn
        g_quats[g, 3] = (gz - z * dot) / qn
