"""``results/<task-slug>/result.json``: one answered task (:class:`ResultRecord`).

Files written before the record had a version named its ``capture`` field ``grasp`` (with the
capture folder under ``capture``); they are read as if written now.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

from pydantic import BaseModel, ConfigDict, Field, model_validator

from ..records import StageRecord

RESULT_FILE = "result.json"
Matrix = list[list[float]]


class Counts(BaseModel):
    """Gaussians of the scene, of the object set and of the part."""

    model_config = ConfigDict(extra="forbid")

    gaussians: int
    object: int
    part: int


class AnswerSource(BaseModel):
    """Where the answer comes from: the capture, how many of its views, and its labelled grasp."""

    model_config = ConfigDict(extra="forbid")

    path: str | None = Field(description="The capture folder the views came from (None: the scene alone).")
    frames: int = Field(description="Capture views known to the query (heat maps are rendered at some of them).")
    T_E_object: Any = Field(default=None, description=(
        "The capture's labels.json ``grasp`` (the held object's labelled pose in E) as given, when it has one."))


class ResultRecord(StageRecord):
    """One answered (object, task): the part, its pose and how it was found."""

    FILE: ClassVar[str] = RESULT_FILE
    SCHEMA: ClassVar[int] = 1
    REBUILD: ClassVar[str] = "answer the task again with `gautoao query RUN`"

    schema_version: int = SCHEMA
    object: str
    task: str
    part: str
    part_source: str = Field(description="What chose the part: a selector's name, 'config' or 'given'.")
    part_raw: str = Field(description="The selector's answer before it was matched to the vocabulary.")
    mode: str = Field(description="gautoao (two-stage) or langsplat.")
    level: str = Field(description="The CLIP level the part was found at.")
    T_E_O: Matrix = Field(description="(4, 4) the part frame in E.")
    T_W_O: Matrix | None = Field(description="(4, 4) the part frame in W for the given arm pose, or None.")
    extents_m: list[float]
    confidence: float
    counts: Counts
    timings_s: dict[str, float]
    query_info: dict[str, Any] = Field(description="The query's own record (seed, fill, contrast, gripper).")
    pose: dict[str, Any] = Field(description="The part pose's record (query/pose.py PartPose.to_dict).")
    source: AnswerSource
    versions: dict[str, str] = Field(description="gautoao versions of the query and of the scene.")
    heatmaps: list[str] = Field(default_factory=list, description="heatmap_<k>.png files beside this one.")
    suggested_views: dict[str, Any] | None = Field(
        default=None, description="Below confidence 0.5: the views that would most raise it (views.json), or why none.")

    @model_validator(mode="before")
    @classmethod
    def _unversioned(cls, data: Any) -> Any:
        """A file from before the schema version: ``grasp`` {capture, frames, T_E_object} is ``source``."""
        if isinstance(data, dict) and "schema_version" not in data and "grasp" in data and "source" not in data:
            data = dict(data)
            old = data.pop("grasp")
            if isinstance(old, dict):
                old = {("path" if k == "capture" else k): v for k, v in old.items()}
            data["source"] = old
        return data


def read_results(results_dir: Path) -> list[tuple[Path, ResultRecord]]:
    """(folder, record) of every ``results/*/result.json``, in folder order."""
    return [(p.parent, ResultRecord.read(p)) for p in sorted(Path(results_dir).glob(f"*/{RESULT_FILE}"))]
