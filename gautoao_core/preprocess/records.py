"""The preprocess stage's records: ``frames.json`` (:class:`FramesIndex`, what later stages read)
and ``report.json`` (:class:`PreprocessReport`, every mask decision of every frame)."""

from __future__ import annotations

from typing import Any, ClassVar

from pydantic import BaseModel, ConfigDict, Field

from ..records import StageRecord
from ..types import LEVELS

_REBUILD = "re-run the preprocess stage"


class FrameStatus(BaseModel):
    """Whether a capture frame is used, and why not."""

    model_config = ConfigDict(extra="forbid")

    index: int = Field(description="The frame's index in the capture.")
    name: str
    used: bool = True
    reason: str = ""
    n_masks: dict[str, int] = Field(default_factory=dict, description="Masks kept per level.")


class FramesIndex(StageRecord):
    """frames.json: the frames and the layout of their features."""

    model_config = ConfigDict(extra="forbid")
    FILE: ClassVar[str] = "frames.json"
    REBUILD: ClassVar[str] = _REBUILD

    schema_version: int = 1
    frames: list[FrameStatus]
    levels: list[str] = Field(default_factory=lambda: [str(lv) for lv in LEVELS])
    clip_dim: int | None = None
    dino_dim: int | None = Field(default=None, description="Stored DINO channels (after the optional PCA).")
    dino_model_dim: int | None = Field(default=None, description="The DINO model's own channels.")
    feature_stride: int | None = None
    feature_size: list[int] | None = Field(default=None, description="[w, h] of the feature maps.")
    mask_stride: int | None = None
    theta_d: float | None = None
    models: list[str] = Field(default_factory=list, description="Identities of the segmenter, CLIP and DINO models.")
    reused_from_cache: int = 0

    def used(self) -> list[FrameStatus]:
        return [f for f in self.frames if f.used]


class FrameReport(FrameStatus):
    """One frame's entry of report.json: its status and every mask decision."""

    model_config = ConfigDict(extra="ignore")  # a cached entry may carry keys of an older version

    key: str = Field(description="The frame's cache key (content + model identities + options).")
    masks: list[dict[str, Any]] = Field(description="level, index, area, R_d, inside, kept, reason per mask.")
    seconds: float | None = None


class PreprocessReport(StageRecord):
    """report.json (report.md is its table)."""

    FILE: ClassVar[str] = "report.json"
    REBUILD: ClassVar[str] = _REBUILD

    schema_version: int = 1
    theta_d: float
    frames: list[FrameReport]
