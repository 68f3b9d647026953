"""The gripper's known geometry in E, to tell the gripper from what it holds.

The gripper is rigid in E and the same in every frame, so its shape in E is known before any
capture: from the arm's tool geometry (a CAD model of the fingers at their opening). An arm plugin
reports it through :meth:`gautoao_core.interfaces.Arm.tool_model`; the capture stage stores it in
the sidecar's ``sources["tool"]`` and the query reads it from there.

Format (JSON-ready)::

    {"frame": "E", "boxes": [{"T_E_B": 4x4 nested list, "size": [sx, sy, sz]}, ...],
     "grasp": [same form], "source": "..."}

Each box is centred at the origin of its frame B, axis-aligned there, ``size`` its full edge lengths
in metres. ``boxes`` cover the gripper (they bound cylinders and other parts too); ``grasp`` (optional)
covers the space between the finger pads, where whatever is there is what the fingers hold. A
Gaussian is gripper when its centre lies inside a box grown by a margin (the arm's calibration
accuracy plus the depth noise: the reconstruction lives in the *reported* E) and not inside a grasp
box shrunk by the same margin. The pads' inner faces are as uncertain as the rest of the gripper, and
where the pad is wider than the held object its face is seen beside it: what lies within the margin of
a pad is gripper. The held object loses only what touches the pads, which the pads hide from the camera.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import GautoaoError


class ToolModelError(GautoaoError):
    """A tool model (sidecar ``sources.tool``) is malformed."""


@dataclass(frozen=True)
class ToolModel:
    """Oriented boxes in E. T_E_B: (B, 4, 4); size: (B, 3) full edge lengths (m)."""

    T_E_B: np.ndarray
    size: np.ndarray
    source: str = ""
    #: (G, 4, 4), (G, 3): the grasp gap between the pads (never gripper)
    grasp_T_E_B: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 4)))
    grasp_size: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ToolModel:
        if d.get("frame", "E") != "E":
            raise ToolModelError(f"tool model: frame must be 'E', got {d.get('frame')!r}")
        T, size = _boxes(d.get("boxes"), "boxes")
        gT, gsize = _boxes(d.get("grasp") or [], "grasp")
        return cls(T, size, str(d.get("source", "")), gT, gsize)

    def to_dict(self) -> dict[str, Any]:
        as_list = lambda Ts, ss: [{"T_E_B": T.tolist(), "size": s.tolist()} for T, s in zip(Ts, ss, strict=True)]  # noqa: E731
        return {"frame": "E", "source": self.source, "boxes": as_list(self.T_E_B, self.size),
                "grasp": as_list(self.grasp_T_E_B, self.grasp_size)}

    def inside(self, points_E: np.ndarray, margin_m: float) -> np.ndarray:
        """(N,) bool: points (N, 3) in E inside a gripper box grown by ``margin_m`` on every side and
        outside every grasp box shrunk by ``margin_m`` on every side."""
        pts = np.asarray(points_E, np.float64)
        # the pads' inner faces bound the grasp box and are as uncertain as every other gripper surface:
        # within the margin of them is gripper (what the fingers hold touches them only where the pads hide it)
        return (_in_any(pts, self.T_E_B, self.size, margin_m)
                & ~_in_any(pts, self.grasp_T_E_B, self.grasp_size, -max(margin_m, 1e-9)))


def _in_any(pts: np.ndarray, Ts: np.ndarray, sizes: np.ndarray, margin: float) -> np.ndarray:
    out = np.zeros(len(pts), bool)
    for T, s in zip(Ts, sizes, strict=True):
        local = (pts - T[:3, 3]) @ T[:3, :3]  # into B: R^T (p - t)
        out |= (np.abs(local) <= s / 2 + margin).all(axis=1)
    return out


def _boxes(items: Any, key: str) -> tuple[np.ndarray, np.ndarray]:
    """(B, 4, 4) poses and (B, 3) sizes of a tool model's box list ``key``."""
    try:
        T = np.asarray([b["T_E_B"] for b in items], np.float64).reshape(-1, 4, 4)
        size = np.asarray([b["size"] for b in items], np.float64).reshape(-1, 3)
    except (KeyError, TypeError, ValueError) as exc:
        raise ToolModelError(f"tool model '{key}': {exc!r}; expected a list of {{'T_E_B': 4x4, 'size': [sx, sy, sz]}} "
                             "(docs/architecture.md)") from exc
    if len(T) != len(size) or not (np.isfinite(T).all() and np.isfinite(size).all()) or (size <= 0).any():
        raise ToolModelError(f"tool model '{key}': every box needs a finite 4x4 T_E_B and three positive sizes (metres)")
    return T, size


def tool_from_sidecar(sidecar: dict[str, Any] | None) -> ToolModel | None:
    """The tool model a capture's sidecar stores (``sources.tool``), or None when it has none."""
    tool = ((sidecar or {}).get("sources") or {}).get("tool")
    return ToolModel.from_dict(tool) if tool else None
