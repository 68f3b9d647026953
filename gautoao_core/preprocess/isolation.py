"""Object isolation for the static-camera, moving-object setup, and the depth-coverage filter.

Everything static in the world moves relative to the end-effector, so it must be removed before
fitting. Two cues are combined: the segmenter's masks, prompted at the projection of the held
object's centre (known from T_W_E and T_W_C), and a depth window: a pixel's back-projected point,
taken into E, must lie within ``radius_m`` of that centre.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..geometry import backproject, invert, transform_points
from ..types import Prompts
from .config import IsolationOptions


def valid_depth(depth: np.ndarray) -> np.ndarray:
    """bool HxW: pixels with a depth reading (finite and > 0)."""
    return np.isfinite(depth) & (depth > 0)


def depth_coverage(masks: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """R_d = A_d / A_m per mask: float (M,), masks bool (M, H, W); 0 for empty masks."""
    if len(masks) == 0:
        return np.zeros(0)
    valid = valid_depth(depth)
    area = masks.reshape(len(masks), -1).sum(1)
    with_depth = (masks & valid[None]).reshape(len(masks), -1).sum(1)
    return np.where(area > 0, with_depth / np.maximum(area, 1), 0.0)


def center_in_camera(T_E_C: np.ndarray, center_E: np.ndarray) -> np.ndarray:
    """The object centre in camera coordinates (3,)."""
    return transform_points(invert(T_E_C), np.asarray(center_E, float)[None])[0]


def depth_window(depth: np.ndarray, K: np.ndarray, T_E_C: np.ndarray, opts: IsolationOptions) -> np.ndarray:
    """bool HxW: pixels with valid depth whose point in E is within radius_m of center_E."""
    pts, vu = backproject(depth, K)
    inside = np.zeros(depth.shape, bool)
    if len(pts):
        pE = transform_points(T_E_C, pts)
        near = np.linalg.norm(pE - np.asarray(opts.center_E), axis=1) <= opts.radius_m
        inside[vu[near, 0], vu[near, 1]] = True
    return inside


def prompts_for(K: np.ndarray, T_E_C: np.ndarray, shape: tuple[int, int], opts: IsolationOptions) -> Prompts:
    """Point prompt at the projected object centre (or the configured point/box)."""
    h, w = shape
    box = tuple(opts.prompt_box) if opts.prompt_box else None
    if opts.prompt_point is not None:
        return Prompts(np.array([opts.prompt_point], float), np.array([1]), box)  # type: ignore[arg-type]
    c = center_in_camera(T_E_C, np.asarray(opts.center_E))
    if c[2] <= 0:
        return Prompts(None, None, box)  # type: ignore[arg-type]
    uv = K[:2, :2] @ (c[:2] / c[2]) + K[:2, 2]
    if not (0 <= uv[0] < w and 0 <= uv[1] < h):
        return Prompts(None, None, box)  # type: ignore[arg-type]
    return Prompts(uv[None], np.array([1]), box)  # type: ignore[arg-type]


@dataclass
class MaskDecision:
    level: str
    index: int
    area: int
    coverage: float
    inside: float
    kept: bool
    reason: str

    def to_json(self) -> dict[str, Any]:
        return {"level": self.level, "index": self.index, "area": self.area, "R_d": round(self.coverage, 4),
                "inside": round(self.inside, 4), "kept": self.kept, "reason": self.reason}


@dataclass
class Isolation:
    """Result for one frame: the object+gripper mask, kept masks per level, and every decision."""

    object_mask: np.ndarray
    kept: dict[str, np.ndarray]  # level -> indices of kept masks
    decisions: list[MaskDecision] = field(default_factory=list)

    @property
    def usable(self) -> bool:
        return len(self.kept.get("whole", ())) > 0


def isolate(masks: dict[str, np.ndarray], depth: np.ndarray, window: np.ndarray, *, theta_d: float,
            min_pixels: int, opts: IsolationOptions, box: tuple[float, float, float, float] | None = None) -> Isolation:
    """Decide which masks belong to the held object (and gripper) and pass the coverage filter.

    masks: level -> bool (M, H, W). The object mask is the union of the kept 'whole' masks and
    the depth window (empty when no whole mask is kept: the frame is then unusable); finer masks
    are kept when they pass the filter and mostly lie inside it.
    """
    valid = valid_depth(depth)
    decisions: list[MaskDecision] = []
    kept: dict[str, np.ndarray] = {}
    roi = np.ones(depth.shape, bool)
    if box is not None:
        x0, y0, x1, y1 = (int(round(v)) for v in box)
        roi[:] = False
        roi[max(y0, 0):max(y1, 0), max(x0, 0):max(x1, 0)] = True

    def judge(level: str, m: np.ndarray, inside: float, need_inside: float) -> tuple[bool, str, float]:
        area = int(m.sum())
        cov = float((m & valid).sum() / area) if area else 0.0
        if area < min_pixels:
            return False, f"smaller than {min_pixels} px", cov
        if cov < theta_d:
            return False, f"depth coverage R_d={cov:.2f} < theta_d={theta_d:.2f}", cov
        if inside < need_inside:
            return False, f"only {inside:.0%} inside the object (background or static scene)", cov
        return True, "kept", cov

    whole = masks.get("whole", np.zeros((0,) + depth.shape, bool))
    obj = np.zeros(depth.shape, bool)
    idx = []
    for i, m in enumerate(whole):
        m = m & roi
        md = m & valid
        inside = float((md & window).sum() / md.sum()) if md.any() else 0.0
        ok, why, cov = judge("whole", m, inside, opts.min_inside)
        decisions.append(MaskDecision("whole", i, int(m.sum()), cov, inside, ok, why))
        if ok:
            obj |= m
            idx.append(i)
    kept["whole"] = np.array(idx, int)
    if idx:
        # The segmenter misses or merges segments; pixels the depth window places on the held
        # object belong to it even when no kept mask covers them (measured on the simulated
        # default: mask IoU with the true object+gripper 0.75 from masks alone, 0.88 with the window).
        obj |= window & roi
    for level in ("part", "subpart"):
        idx = []
        for i, m in enumerate(masks.get(level, [])):
            area = int(m.sum())
            inside = float((m & obj).sum() / area) if area else 0.0
            ok, why, cov = judge(level, m, inside, opts.min_part_overlap)
            decisions.append(MaskDecision(level, i, area, cov, inside, ok, why))
            if ok:
                idx.append(i)
        kept[level] = np.array(idx, int)
    return Isolation(obj, kept, decisions)
