"""Ground truth: what only simulations and the evaluation may see.

Label maps (``labels/`` of a capture, ``Frame.labels``) are uint8 HxW: :data:`BACKGROUND` 0,
:data:`GRIPPER` 1, and part k of the held object :data:`PART_BASE` + k. ``labels.json`` names
them (``parts``: id -> name) and describes the object (``object``, ``description``, ``class``,
``tasks``, ``synonyms``). Real models never see any of it: the preprocess stage hands a
:class:`GroundTruth` to the segmenter and feature extractors inside ``ImageInput.truth`` only when
the capture has labels, and only the simulated models read it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

BACKGROUND = 0
GRIPPER = 1
#: Part k of the held object has label PART_BASE + k; every label below it is not the object.
PART_BASE = 10


def part_label(k: int) -> int:
    """The label of the object's k-th part."""
    return PART_BASE + k


def is_part(labels: Any) -> Any:
    """True where a label (scalar or array) belongs to the held object."""
    return np.asarray(labels) >= PART_BASE


def part_names(info: Mapping[str, Any] | None) -> dict[int, str]:
    """label id -> part name of the object's parts in ``labels.json`` content (ids from PART_BASE)."""
    parts = (info or {}).get("parts") or {}
    return {int(k): str(v) for k, v in sorted(parts.items(), key=lambda kv: int(kv[0])) if int(k) >= PART_BASE}


@dataclass(frozen=True)
class GroundTruth:
    """One view's ground truth, for the simulated models.

    labels: uint8 HxW label map. view_id: the frame's index (seeds view-dependent errors).
    label_names: label id -> name (0 background, 1 gripper, PART_BASE + k parts).
    object_description: the held object's description, e.g. "a bouquet of sunflowers".
    """

    labels: np.ndarray
    view_id: int = 0
    label_names: dict[int, str] | None = None
    object_description: str | None = None

    @classmethod
    def of_view(cls, labels: np.ndarray | None, view_id: int, info: Mapping[str, Any] | None) -> GroundTruth | None:
        """The truth of view ``view_id`` from its label map and the capture's ``labels.json``
        content; None without a label map."""
        if labels is None:
            return None
        parts = (info or {}).get("parts")
        names = {int(k): str(v) for k, v in parts.items()} if isinstance(parts, Mapping) else None
        if names is not None:
            names.setdefault(GRIPPER, "gripper")
        desc = (info or {}).get("description") or (info or {}).get("object")
        return cls(labels, view_id, names, desc)
