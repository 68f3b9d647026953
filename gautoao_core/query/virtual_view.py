"""The virtual view of the two-stage query: its framing on the object, renders of per-Gaussian channels, and
the DINO foreground mask (PCA-1 of the rendered DINO features, sign chosen by the rendered object relevancy)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import GautoaoError
from .outputs import DinoForeground
from .relevancy import l2_normalise

if TYPE_CHECKING:
    from .engine import QueryScene


def row_norms(x: np.ndarray) -> np.ndarray:
    """(M,) L2 norms of the rows of (M, 3) points; np.linalg.norm(axis=1) reduces along the short axis, 7x slower."""
    return np.sqrt(np.einsum("ij,ij->i", x, x))


def virtual_view(means: np.ndarray, size: int, fov_margin: float = 1.15) -> tuple[np.ndarray, np.ndarray]:
    """A pinhole view looking at the centroid along the axis of least extent.

    Returns (viewmat world-to-camera 4x4, K 3x3). The axis sign is fixed (towards +z, +y, +x of E
    first) so the view is deterministic.
    """
    c = means.mean(0)
    evals, evecs = np.linalg.eigh(np.cov((means - c).T) + 1e-12 * np.eye(3))
    fwd = evecs[:, 0]
    for ref in (np.array([0, 0, 1.0]), np.array([0, 1.0, 0]), np.array([1.0, 0, 0])):
        if abs(fwd @ ref) > 1e-3:
            fwd = fwd * np.sign(fwd @ ref)
            break
    up = evecs[:, 2] - (evecs[:, 2] @ fwd) * fwd
    right = np.cross(fwd, l2_normalise(up))
    R_wc = np.stack([right, np.cross(fwd, right), fwd], axis=1)  # columns: camera x, y (down), z in E
    radius = float(np.percentile(row_norms(means - c), 99)) * fov_margin + 1e-3
    f = size * 0.5 / np.tan(np.radians(25))
    dist = radius / np.tan(np.radians(25)) + radius
    eye = c - fwd * dist
    T_E_C = np.eye(4)
    T_E_C[:3, :3] = R_wc
    T_E_C[:3, 3] = eye
    view = np.linalg.inv(T_E_C)
    K = np.array([[f, 0, size / 2], [0, f, size / 2], [0, 0, 1.0]])
    return view, K


def render_channels(splatter: Any, scene: QueryScene, channels: np.ndarray, viewmat: np.ndarray, K: np.ndarray,
                    width: int, height: int, keep: np.ndarray | None = None, chunk: int = 64,
                    scale_factor: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Render (N, D) per-Gaussian channels; returns (image (H, W, D), depth (H, W), alpha (H, W)).

    keep: indices of the Gaussians to render (default all); ``channels`` is (N, D) for all of
    them, or (len(keep), D) already restricted. scale_factor multiplies every radius."""
    sel = np.arange(len(scene)) if keep is None else keep
    if channels.shape[0] != len(sel):
        channels = channels[sel]
    return render_gaussians(splatter, gaussian_tensors(scene, sel, scale_factor), channels, viewmat, K, width, height,
                            chunk)


def gaussian_tensors(scene: QueryScene, sel: np.ndarray, scale_factor: float = 1.0) -> dict[str, Any]:
    """The float32 torch tensors (means "m", quats "q", scales "s" times ``scale_factor``, opacities "o")
    of the Gaussians ``sel`` (indices), as :func:`render_gaussians` takes them."""
    import torch

    t = {k: torch.as_tensor(np.ascontiguousarray(v[sel]), dtype=torch.float32)
         for k, v in (("m", scene.means), ("q", scene.quats), ("s", scene.scales), ("o", scene.opacities))}
    if scale_factor != 1.0:
        t["s"] = t["s"] * float(scale_factor)
    return t


def render_gaussians(splatter: Any, t: dict[str, Any], channels: np.ndarray, viewmat: np.ndarray, K: np.ndarray,
                     width: int, height: int, chunk: int = 64) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`render_channels` of the Gaussians in ``t`` (:func:`gaussian_tensors`); channels (M, D) theirs."""
    import torch

    vm = torch.as_tensor(viewmat, dtype=torch.float32)[None]
    Ks = torch.as_tensor(K, dtype=torch.float32)[None]
    parts, depth, alpha = [], None, None
    with torch.no_grad():
        for s in range(0, channels.shape[1], chunk):
            col = torch.as_tensor(np.ascontiguousarray(channels[:, s:s + chunk]), dtype=torch.float32)
            out = splatter.rasterize(t["m"], t["q"], t["s"], t["o"], col, vm, Ks, width, height)
            parts.append(out.colors[0].numpy())
            if depth is None:
                depth, alpha = out.depths[0, ..., 0].numpy(), out.alphas[0, ..., 0].numpy()
    if depth is None or alpha is None:
        raise GautoaoError("render_channels: no channels to render (channels has 0 columns)")
    return np.concatenate(parts, axis=2), depth, alpha


def view_subset(scene: QueryScene, keep: np.ndarray, max_gaussians: int) -> tuple[np.ndarray, float]:
    """The Gaussians of ``keep`` the virtual view renders and their radius factor (see
    ``TwoStageOptions.view_max_gaussians``); a fixed random subset, drawn once per scene."""
    if max_gaussians <= 0 or len(keep) <= max_gaussians:
        return keep, 1.0
    key = ("view_subset", len(keep), int(keep[0]), int(keep[-1]), int(max_gaussians))
    if key not in scene.cache:
        pick = np.sort(np.random.default_rng(0).choice(len(keep), max_gaussians, replace=False))
        scene.cache[key] = keep[pick]
    return scene.cache[key], float(np.sqrt(len(keep) / max_gaussians))


def dino_foreground(splatter: Any, scene: QueryScene, obj_rel: np.ndarray, keep: np.ndarray, size: int,
                    frame_on: np.ndarray | None = None, max_gaussians: int = 0) -> DinoForeground:
    """Render DINO + object relevancy of ``keep`` (at most ``max_gaussians`` of them, 0 = all, see
    :func:`view_subset`) from the virtual view framed on ``frame_on``; PCA-1 mask with an automatic sign."""
    view, K = virtual_view(scene.means[keep if frame_on is None else frame_on], size)
    sub, grow = view_subset(scene, keep, max_gaussians)
    key = ("view_dino", len(sub), int(sub[0]), int(sub[-1]))
    if key not in scene.cache:  # the subset is fixed per scene, so are its DINO rows
        scene.cache[key] = np.ascontiguousarray(scene.dino[sub], np.float32)
    dino = scene.cache[key]
    chans = np.empty((len(sub), dino.shape[1] + 1), np.float32)
    chans[:, :-1] = dino
    chans[:, -1] = obj_rel[sub]
    t_key = ("view_tensors", len(sub), int(sub[0]), int(sub[-1]), grow)
    if t_key not in scene.cache:  # the subset's Gaussians as tensors, also fixed per scene
        scene.cache[t_key] = gaussian_tensors(scene, sub, grow)
    img, depth, alpha = render_gaussians(splatter, scene.cache[t_key], chans, view, K, size, size, chunk=chans.shape[1])
    covered = alpha > 0.5
    if covered.sum() < 4:
        raise GautoaoError("query: the virtual view sees nothing of the scene (empty or degenerate model)")
    feats = img[..., :-1][covered] / alpha[covered][:, None]
    rel = img[..., -1] / np.maximum(alpha, 1e-6)
    mu = feats.mean(0)
    x = (feats - mu).astype(np.float64)
    _, evecs = np.linalg.eigh(x.T @ x)  # (D, D): far cheaper than an SVD of the (pixels, D) matrix
    proj = np.zeros(alpha.shape, np.float32)
    proj[covered] = x @ evecs[:, -1]
    pos = covered & (proj > 0)
    neg = covered & (proj <= 0)
    mean_rel = lambda m: float(rel[m].mean()) if m.any() else -1.0  # noqa: E731
    sign = 1 if mean_rel(pos) >= mean_rel(neg) else -1
    mask = pos if sign > 0 else neg
    dino_img = np.zeros(alpha.shape + (scene.dino.shape[1],), np.float32)
    dino_img[covered] = feats
    return DinoForeground(view=view, K=K, mask=mask, relevancy=rel, depth=depth, dino=dino_img, alpha=alpha,
                          sign=sign, coverage=float(mask.sum() / covered.sum()))
