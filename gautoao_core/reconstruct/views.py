"""Per-view camera tensors, mask boxes and crops, and renders of a model from given poses."""

from __future__ import annotations

from typing import Any

import numpy as np

from .appearance import rgb_of, shading_tensors
from .gaussians import GaussianModel, activated
from .poses import world_to_camera


def camera_tensors(T_E_C: np.ndarray, K: np.ndarray) -> tuple[Any, Any]:
    """viewmats (C, 4, 4) and Ks (C, 3, 3) float32 tensors for the splatter, from poses and a capture's
    K (converted to the rasteriser's pixel-centre convention, :func:`~gautoao_core.geometry.raster_K`)."""
    import torch

    from ..geometry import raster_K

    vm = torch.from_numpy(world_to_camera(np.asarray(T_E_C).reshape(-1, 4, 4)).astype(np.float32))
    Ks = torch.from_numpy(np.repeat(raster_K(K).astype(np.float32)[None], vm.shape[0], 0))
    return vm, Ks


def render(splatter: Any, model: GaussianModel | dict[str, Any], T_E_C: np.ndarray, K: np.ndarray, width: int,
           height: int, colors: Any = None, shading: dict[str, Any] | None = None,
           R_W_C: np.ndarray | None = None) -> Any:
    """Render C views (no grad unless ``colors`` requires it). Returns the RasterOutput.

    With view-dependent colour (SH degree > 0) and no ``colors`` given, each view is rendered on its
    own with its colours and the outputs are stacked.
    """
    import torch

    from ..interfaces import RasterOutput

    params = model.torch_params() if isinstance(model, GaussianModel) else model
    vm, Ks = camera_tensors(T_E_C, K)
    means, quats, scales, opac = (t.detach() for t in activated(params))
    if colors is not None:
        ctx = torch.enable_grad() if colors.requires_grad else torch.no_grad()
        with ctx:
            return splatter.rasterize(means, quats, scales, opac, colors, vm, Ks, width, height)
    T = np.asarray(T_E_C).reshape(-1, 4, 4)
    outs = []
    with torch.no_grad():
        for c in range(len(T)):
            centre = torch.from_numpy(T[c, :3, 3].astype(np.float32))
            sh = shading_tensors(shading) if R_W_C is not None else None
            R = torch.from_numpy((T[c, :3, :3] @ np.asarray(R_W_C).T).astype(np.float32)) if sh is not None else None
            outs.append(splatter.rasterize(means, quats, scales, opac, rgb_of(params, centre, sh, R).detach(),
                                           vm[c:c + 1], Ks[c:c + 1], width, height))
    return RasterOutput(torch.cat([o.colors for o in outs]), torch.cat([o.depths for o in outs]),
                        torch.cat([o.alphas for o in outs]), outs[0].meta if len(outs) == 1 else {})


def mask_boxes(mask: np.ndarray, margin: float) -> np.ndarray:
    """int (V, 4) boxes ``(x0, y0, x1, y1)`` (half-open) around each mask, grown by ``margin`` x the
    box size plus 8 px, clipped to the image; the full image for an empty mask."""
    V, H, W = mask.shape
    out = np.zeros((V, 4), np.int64)
    for k in range(V):
        ys, xs = np.nonzero(mask[k])
        if len(xs) == 0:
            out[k] = (0, 0, W, H)
            continue
        mx = int(margin * (xs.max() - xs.min() + 1)) + 8
        my = int(margin * (ys.max() - ys.min() + 1)) + 8
        out[k] = (max(xs.min() - mx, 0), max(ys.min() - my, 0), min(xs.max() + 1 + mx, W), min(ys.max() + 1 + my, H))
    return out


def view_boxes(mask: np.ndarray, crop: bool, margin: float) -> np.ndarray:
    """int (V, 4) boxes each view is rendered in: :func:`mask_boxes` with ``crop``, else the full image."""
    if crop:
        return mask_boxes(mask, margin)
    V, H, W = mask.shape
    return np.tile(np.array([0, 0, W, H], np.int64), (V, 1))


def crop_view(vm: Any, Ks: Any, k: int, box: Any) -> tuple[Any, Any, int, int]:
    """(viewmat (1, 4, 4), K (1, 3, 3), width, height) of view k rendered inside ``box`` (x0, y0, x1, y1):
    the principal point moves by the box's corner."""
    x0, y0, x1, y1 = (int(v) for v in box)
    K = Ks[k:k + 1].clone()
    K[:, 0, 2] -= x0
    K[:, 1, 2] -= y0
    return vm[k:k + 1], K, x1 - x0, y1 - y0


def dilate_masks(mask: np.ndarray, px: int) -> np.ndarray:
    """bool (V, H, W): each mask grown by ``px`` pixels (square structuring element)."""
    if px <= 0:
        return mask.astype(bool)
    import cv2

    ker = np.ones((2 * px + 1, 2 * px + 1), np.uint8)
    return np.stack([cv2.dilate(m.astype(np.uint8), ker) > 0 for m in mask])
