"""A small synthetic in-hand capture (analytic spheres) with a matching preprocess output.

A named stand-in for development and tests: it does not replace the simulated world of
``plugins/sim``; it only needs numpy, so the reconstruct tests stay independent of other stages.
The object is a few textured spheres rigid in E (three "parts"); the camera is static in W and
the wrist turns about E's z axis. Depth, masks (all sphere pixels) and labels are exact.

The preprocess output follows the contract of ``RUN/preprocess``: ``frames.json``,
``masks/<name>.png`` and ``features/<name>.npz`` whose per-pixel "CLIP" and "DINO" features are
fixed random unit vectors per part (one set per level), so lifting can be checked exactly.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ..capture import CaptureWriter, atomic_write_png, frame_name
from ..errors import GautoaoError
from ..geometry import make_T, rotvec_to_matrix
from ..truth import GroundTruthInfo, part_label
from ..types import LEVELS, ArmState, Frame, Intrinsics

#: (centre xyz in E, radius, part id) of the spheres: a "head", a "stem" of two spheres, a "leaf".
SPHERES = (
    ((0.0, 0.0, 0.16), 0.035, 0),
    ((0.0, 0.0, 0.11), 0.018, 1),
    ((0.0, 0.0, 0.08), 0.018, 1),
    ((0.03, 0.0, 0.10), 0.015, 2),
)
PART_COLORS = np.array([[0.95, 0.75, 0.1], [0.2, 0.6, 0.2], [0.1, 0.4, 0.8]])


def _texture(p_e: np.ndarray, part: np.ndarray) -> np.ndarray:
    """Smooth colour pattern on the surface (so image fitting is not trivially flat)."""
    base = PART_COLORS[part]
    wave = 0.5 + 0.5 * np.sin(120.0 * p_e[:, 0]) * np.cos(90.0 * p_e[:, 1] + 60.0 * p_e[:, 2])
    return np.clip(base * (0.55 + 0.45 * wave[:, None]), 0.0, 1.0)


def _camera_pose() -> np.ndarray:
    """T_W_C: camera 0.25 m from the TCP region, looking along +y of W (OpenCV axes)."""
    R = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # columns: cam x,y,z in W
    return make_T(R, np.array([0.0, -0.25, 0.125]))


def _arm_pose(angle: float, tilt: float) -> np.ndarray:
    """T_W_E: TCP at the origin, E's z axis up (tilted a little), turned by ``angle`` about it."""
    R = rotvec_to_matrix(np.array([tilt, 0.0, 0.0])) @ rotvec_to_matrix(np.array([0.0, 0.0, angle]))
    return make_T(R, np.zeros(3))


#: Lambertian terms of the optional shading (``highlight``); the light is fixed in W.
AMBIENT, DIFFUSE = 0.4, 0.7
LIGHT_W = np.array([-0.4, -0.8, 0.45]) / np.linalg.norm([-0.4, -0.8, 0.45])


def render_view(T_E_C: np.ndarray, intr: Intrinsics, highlight: tuple[float, float] | None = None,
                light_E: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ray-cast the spheres: rgb float (H,W,3), depth float32 (H,W) z in metres, part int (H,W) (-1 none).

    highlight: (strength, shininess) of a white Blinn-Phong highlight on every sphere; the texture is
    then shaded ``ambient + diffuse * max(0, n . L)`` under the light ``light_E`` (unit, in E)."""
    if highlight is not None and light_E is None:
        raise ValueError("render_view: a highlight needs light_E, the unit direction towards the light in E")
    H, W = intr.height, intr.width
    v, u = np.mgrid[:H, :W].astype(np.float64)
    # pixel (u, v) is centred on (u, v): the capture convention (docs/capture-format.md)
    d_c = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], -1).reshape(-1, 3)
    R, o = T_E_C[:3, :3], T_E_C[:3, 3]
    d_e = d_c @ R.T  # not normalised: t is then z-depth
    best = np.full(d_e.shape[0], np.inf)
    part = np.full(d_e.shape[0], -1)
    for centre, radius, pid in SPHERES:
        oc = o - np.asarray(centre)
        a = (d_e * d_e).sum(1)
        b = 2 * (d_e @ oc)
        c = oc @ oc - radius * radius
        disc = b * b - 4 * a * c
        ok = disc > 0
        t = np.where(ok, (-b - np.sqrt(np.where(ok, disc, 0))) / (2 * a), np.inf)
        t = np.where(t > 0, t, np.inf)
        closer = t < best
        best = np.where(closer, t, best)
        part = np.where(closer, pid, part)
    hit = np.isfinite(best)
    rgb = np.zeros((d_e.shape[0], 3))
    p = o + d_e[hit] * best[hit, None]
    rgb[hit] = _texture(p, part[hit])
    if highlight is not None:
        centres = np.array([c for c, _, _ in SPHERES])[part[hit]]
        radii = np.array([r for _, r, _ in SPHERES])[part[hit]]
        n = (p - centres) / radii[:, None]
        view = o - p
        view /= np.linalg.norm(view, axis=1, keepdims=True)
        ndl = np.clip(n @ light_E, 0.0, None)
        h = view + light_E
        h /= np.linalg.norm(h, axis=1, keepdims=True)
        ndh = np.clip((n * h).sum(1), 0.0, 1.0)
        ks, shininess = highlight
        rgb[hit] = rgb[hit] * (AMBIENT + DIFFUSE * ndl)[:, None] + (ks * ndh ** shininess * (ndl > 0))[:, None]
    # A textured static background (moves in E, so it must be masked out by the fit).
    # (a function of the ray's direction, so it is the same scene at any resolution)
    rgb[~hit] = 0.3 + 0.2 * np.sin(2.9 * d_c[~hit, :1] + np.array([0.0, 1.0, 2.0]))
    depth = np.where(hit, best, 0.0).astype(np.float32)
    return rgb.reshape(H, W, 3), depth.reshape(H, W), part.reshape(H, W)


def write_synthetic_capture(root: str | Path, n_frames: int = 12, width: int = 64, height: int = 48,
                            seed: int = 0, T_W_C_error: np.ndarray | None = None, supersample: int = 1,
                            highlight: tuple[float, float] | None = None) -> Path:
    """Write a capture folder of the sphere object; returns its path.

    supersample: odd rays per pixel along each axis; colour is their mean (edges mix the spheres
    and the background, as a camera's pixels do), depth and labels come from the centre ray.

    highlight: (strength, shininess): shade the spheres under a light fixed in W (``LIGHT_W``) with a
    white Blinn-Phong highlight, as the sim renderer does; None = unshaded texture.

    T_W_C_error: a calibration error: the capture records ``T_W_C @ T_W_C_error`` while the
    images are rendered from the true ``T_W_C`` (what a wrong hand-eye calibration does).
    """
    if supersample < 1 or supersample % 2 == 0:
        raise ValueError(f"supersample must be an odd number >= 1 (got {supersample}): the centre ray gives depth and labels")
    rng = np.random.default_rng(seed)
    f = 1.2 * width
    intr = Intrinsics(width, height, f, f, width / 2, height / 2)
    T_W_C = _camera_pose()
    truth = GroundTruthInfo(object="synthetic spheres", parts={part_label(0): "head", part_label(1): "stem", part_label(2): "leaf"})
    reported = T_W_C if T_W_C_error is None else T_W_C @ np.asarray(T_W_C_error, np.float64)
    w = CaptureWriter(root, intr, reported, ground_truth=truth, sources={"camera": {"plugin": "synthetic"}})
    for i in range(n_frames):
        angle = 2 * np.pi * i / n_frames
        tilt = 0.35 * np.sin(4 * np.pi * i / n_frames)
        T_W_E = _arm_pose(angle, tilt)
        T_E_C = np.linalg.inv(T_W_E) @ T_W_C
        shade = {"highlight": highlight, "light_E": T_W_E[:3, :3].T @ LIGHT_W} if highlight else {}
        if supersample > 1:
            s, c = supersample, supersample // 2
            hi = Intrinsics(width * s, height * s, f * s, f * s, intr.cx * s + c, intr.cy * s + c)
            rgb, depth, part = render_view(T_E_C, hi, **shade)
            rgb = rgb.reshape(height, s, width, s, 3).mean((1, 3))
            depth, part = depth[c::s, c::s].copy(), part[c::s, c::s].copy()
        else:
            rgb, depth, part = render_view(T_E_C, intr, **shade)
        noise = rng.normal(0, 0.004, rgb.shape)
        img = np.clip(np.round((rgb + noise) * 255), 0, 255).astype(np.uint8)
        labels = np.where(part >= 0, 10 + part, 0).astype(np.uint8)
        w.write_frame(Frame(rgb=img, depth=depth, K=intr.K, timestamp=float(i), labels=labels),
                      ArmState(T_W_E=T_W_E, joints=np.array([0, 0, 0, 0, 0, angle], float), timestamp=float(i)),
                      mask=part >= 0)
    return Path(root)


def part_features(dim: int, seed: int) -> np.ndarray:
    """float32 (3, dim) unit vectors, one per part."""
    v = np.random.default_rng(seed).normal(size=(len(PART_COLORS), dim))
    return (v / np.linalg.norm(v, axis=1, keepdims=True)).astype(np.float32)


def write_synthetic_preprocess(capture_root: str | Path, out: str | Path, *, stride: int = 2, clip_dim: int = 512,
                               dino_dim: int = 32, unused: tuple[int, ...] = ()) -> Path:
    """Write ``out`` (= RUN/preprocess) for a synthetic capture, following the preprocess contract.

    Features: per pixel the unit vector of its part (levels use different seeds; "whole" is one
    vector for the whole object), zeros outside the mask, at image size / ``stride``.
    """
    from ..capture import read_capture
    from ..preprocess.features import downsample_index

    cap = read_capture(capture_root)
    out = Path(out)
    frames = []
    level_feats = {lvl: part_features(clip_dim, 10 + k) for k, lvl in enumerate(LEVELS)}
    level_feats["whole"][:] = level_feats["whole"][0]
    dino = part_features(dino_dim, 99)
    for i, fr in enumerate(cap.frames):
        labels = cap.load_labels(i)
        if labels is None:
            raise GautoaoError(f"{capture_root}: frame {fr.name} has no labels image; synthetic features need one")
        mask = labels > 0
        atomic_write_png(out / "masks" / f"{fr.name}.png", (mask * 255).astype(np.uint8))
        lab = downsample_index(labels, stride).astype(int)  # as the preprocess stage samples its index maps
        arrays: dict[str, Any] = {}
        for lvl, feats in level_feats.items():
            arrays[f"clip_{lvl}"] = np.where((lab > 0)[..., None], feats[np.clip(lab - 10, 0, 2)], 0).astype(np.float16)
        arrays["dino"] = np.where((lab > 0)[..., None], dino[np.clip(lab - 10, 0, 2)], 0).astype(np.float16)
        (out / "features").mkdir(parents=True, exist_ok=True)
        np.savez(out / "features" / f"{fr.name}.npz", **arrays)
        used = i not in unused
        frames.append({"index": i, "name": frame_name(i), "used": used, "reason": "" if used else "test: excluded"})
    meta = {"frames": frames, "levels": list(LEVELS), "clip_dim": clip_dim, "dino_dim": dino_dim,
            "feature_stride": stride}
    (out / "frames.json").write_text(json.dumps(meta, indent=2))
    return out
