"""What views tell about a part's surface: which of its Gaussians each view sees, at what incidence
and resolution, and how much a further view would add (the ranking of ``gautoao suggest-views``).

A view sees a part Gaussian when the Gaussian projects inside the image, in front of the camera,
and no other Gaussian of the scene (the gripper's included) lies in front of it along its pixel:
a z-buffer of the scene's Gaussian centres, each widened to its pixel's neighbours so that the
gaps between centres do not let a hidden surface show through, and a Gaussian counts as seen
within :data:`DEPTH_TOL_M` of the nearest depth there. What a view tells about a seen Gaussian
is its incidence (:func:`~.confidence.incidence`) times the view's resolution of the part
(:func:`~.confidence.resolution`), as in :func:`~.confidence.view_coverage`.

A part Gaussian's evidence is the sum of what the views tell about it; the part's known surface
is the mean over its Gaussians of ``1 - exp(-evidence)`` (one view head-on at full resolution
makes a Gaussian 63 % known, a second 86 %). A candidate view's gain is how much it raises
that: a view of surface no view has seen gains most, one more view of surface seen head-on gains
little, however many Gaussians it frames.
"""

from __future__ import annotations

import numpy as np

from .confidence import camera_pixels, incidence, part_extent, resolution

#: A Gaussian counts as seen within this depth (m) of the nearest one along its pixel (the
#: evaluation's visibility tolerance, query/evaluate.py ``gaussian_labels``).
DEPTH_TOL_M = 0.01


def _nearest_depth(u: np.ndarray, v: np.ndarray, z: np.ndarray, width: int, height: int) -> np.ndarray:
    """(height, width) nearest depth per pixel of points at pixel (u, v) (ints, inside) and depth z,
    each point covering its pixel and the 8 around it (inf where none)."""
    depth = np.full(height * width, np.inf)
    np.minimum.at(depth, v * width + u, z)
    img = np.pad(depth.reshape(height, width), 1, constant_values=np.inf)
    return np.min([img[1 + dy:1 + dy + height, 1 + dx:1 + dx + width]
                   for dy in (-1, 0, 1) for dx in (-1, 0, 1)], axis=0)


def surface_evidence(means: np.ndarray, normals: np.ndarray, part: np.ndarray, T_E_C: np.ndarray, K: np.ndarray,
                     width: int, height: int) -> np.ndarray:
    """(V, P) what each view ``T_E_C`` (V, 4, 4; OpenCV axes) tells about each part Gaussian:
    visible (the z-buffer of all ``means`` (N, 3)) x incidence (``normals`` (N, 3)) x the view's
    resolution of the part. ``part`` (P,) indexes the part's Gaussians; K at (width, height)."""
    T = np.asarray(T_E_C, np.float64).reshape(-1, 4, 4)
    means = np.asarray(means, np.float64)
    out = np.zeros((len(T), len(part)))
    if len(part) == 0:
        return out
    pm = means[part]
    centre, size = part_extent(pm)
    terms = incidence(T, pm, normals[part]) * resolution(T, K, centre, size)[:, None]
    for k in range(len(T)):  # one view at a time: the z-buffer projects every Gaussian of the scene
        u, v, z = (a[0] for a in camera_pixels(means, T[k:k + 1], K))
        ui, vi = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
        inside = (z > 1e-4) & (ui >= 0) & (ui < width) & (vi >= 0) & (vi < height)
        nearest = _nearest_depth(ui[inside], vi[inside], z[inside], width, height)
        pu, pv, pz, pin = ui[part], vi[part], z[part], inside[part]
        seen = np.zeros(len(part), bool)
        seen[pin] = pz[pin] <= nearest[pv[pin], pu[pin]] + DEPTH_TOL_M
        out[k] = seen * terms[k]
    return out


def known_surface(evidence: np.ndarray) -> float:
    """The part's known surface (0..1) from its Gaussians' summed evidence (P,)."""
    return float(np.mean(-np.expm1(-np.asarray(evidence, np.float64)))) if len(evidence) else 0.0


def gains(evidence: np.ndarray, each: np.ndarray) -> np.ndarray:
    """(C,) how much each candidate view (rows of ``each``, (C, P)) raises :func:`known_surface`
    over the part's evidence so far (P,)."""
    if each.shape[1] == 0:
        return np.zeros(len(each))
    # 1 - exp(-(e + x)) - (1 - exp(-e)) = exp(-e) * (1 - exp(-x)), per Gaussian
    return (np.exp(-evidence)[None] * -np.expm1(-each)).mean(1)
