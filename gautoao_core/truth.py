"""Ground truth: what only simulations, the capture files and the evaluation may see.

Label maps (``labels/`` of a capture, ``Frame.labels``) are uint8 HxW: :data:`BACKGROUND` 0,
:data:`GRIPPER` 1, and part k of the held object :data:`PART_BASE` + k. A capture's
``labels.json`` is a :class:`GroundTruthInfo`: it names the parts (``parts``: id -> name) and
describes the object (``object``, ``description``, ``class``, ``tasks``, ``synonyms``); it is
read and written only through that model. A source that knows it offers it as
``Camera.ground_truth()``. Real models never see any of it: the preprocess stage hands a
:class:`GroundTruth` to the segmenter and feature extractors inside ``ImageInput.truth`` only when
the capture has labels, and only the simulated models read it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, SerializerFunctionWrapHandler, model_serializer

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


class LabelledTask(BaseModel):
    """One task of ``labels.json`` and the part it needs."""

    model_config = ConfigDict(extra="allow")

    task: str = Field(description='The task, e.g. "put it into the vase".')
    part: str = Field(description="The part the task needs (a name of ``parts``).")


class GroundTruthInfo(BaseModel):
    """A capture's ``labels.json``: the held object's parts, their names and its labelled tasks.

    Keys this model does not name are kept as they are (a file round-trips unchanged).
    """

    model_config = ConfigDict(extra="allow", populate_by_name=True)

    #: Its file name in a capture folder.
    FILE: ClassVar[str] = "labels.json"

    object: str | None = Field(None, description='Short name of the object, e.g. "mug".')
    description: str | None = Field(None, description='Object phrase, e.g. "a bouquet of sunflowers".')
    parts: dict[int, str] = Field(default_factory=dict, description="label id -> part name (ids from PART_BASE).")
    synonyms: dict[str, list[str]] = Field(default_factory=dict, description="part -> other names of it.")
    tasks: list[LabelledTask] = Field(default_factory=list, description="Labelled tasks and their parts.")
    klass: str | None = Field(None, alias="class", description="Evaluation class (docs/evaluation.md).")
    grasp: Any = Field(None, description="The held object's labelled pose in E, when known.")

    @property
    def part_names(self) -> dict[int, str]:
        """label id -> name of the object's parts (ids from PART_BASE), by id."""
        return {k: v for k, v in sorted(self.parts.items()) if k >= PART_BASE}

    @property
    def label_names(self) -> dict[int, str]:
        """label id -> name of every labelled id (the gripper named "gripper" unless given)."""
        return {GRIPPER: "gripper", **self.parts}

    @property
    def label_ids(self) -> set[int]:
        """The ids a labels image may hold: background, gripper and the parts."""
        return {BACKGROUND, GRIPPER} | set(self.parts)

    @property
    def phrase(self) -> str | None:
        """The object phrase a query uses: the description, else the object's name."""
        return self.description or self.object

    @model_serializer(mode="wrap")
    def _as_in_the_file(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        data = handler(self)
        if "klass" in data:  # also inside a record that dumps by field name (meta.json)
            data["class"] = data.pop("klass")
        return data

    def to_json(self) -> dict[str, Any]:
        """The ``labels.json`` content: what was given, ids as text keys."""
        return self.model_dump(mode="json", exclude_unset=True)

    @classmethod
    def problems(cls, data: Any) -> list[str]:
        """Why ``data`` (parsed JSON) is not a ``labels.json``, one line each; [] when it is."""
        if not isinstance(data, dict):
            return [f"expected an object, got {type(data).__name__}"]
        bad: list[str] = []
        parts = data.get("parts", {})
        if not isinstance(parts, dict):
            bad.append(f"'parts' must be an object {{id: name}}, got {type(parts).__name__}")
        else:
            bad += [f"'parts' key {k!r} is not an integer label id" for k in parts if not str(k).isdigit()]
            bad += [f"'parts' {k!r} names no part ({v!r})" for k, v in parts.items() if not isinstance(v, str)]
        synonyms = data.get("synonyms", {})
        if not isinstance(synonyms, dict) or not all(
                isinstance(v, list) and all(isinstance(x, str) for x in v) for v in synonyms.values()):
            bad.append("'synonyms' must be an object {part: [names]}")
        tasks = data.get("tasks", [])
        if not isinstance(tasks, list) or not all(
                isinstance(t, dict) and isinstance(t.get("task"), str) and isinstance(t.get("part"), str) for t in tasks):
            bad.append("'tasks' must be a list of {task: .., part: ..}")
        bad += [f"'{k}' must be text" for k in ("object", "description", "class")
                if data.get(k) is not None and not isinstance(data[k], str)]
        return bad

    @classmethod
    def from_json(cls, data: Any) -> GroundTruthInfo:
        """The model of parsed ``labels.json`` content; ValueError naming the first problem."""
        bad = cls.problems(data)
        if bad:
            raise ValueError(f"{cls.FILE}: {bad[0]}")
        return cls.model_validate(data)

    def save(self, path: Path) -> None:
        """Write ``path`` (a capture's ``labels.json``) atomically."""
        from .capture.files import atomic_write_json

        atomic_write_json(Path(path), self.to_json())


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
    def of_view(cls, labels: np.ndarray | None, view_id: int, info: GroundTruthInfo | None) -> GroundTruth | None:
        """The truth of view ``view_id`` from its label map and the capture's ``labels.json``;
        None without a label map."""
        if labels is None:
            return None
        if info is None:
            return cls(labels, view_id)
        return cls(labels, view_id, info.label_names if "parts" in info.model_fields_set else None, info.phrase)
