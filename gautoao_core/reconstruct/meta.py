"""``RUN/scene/meta.json``: what a scene was built from and how (:class:`SceneMeta`).

Every field has a default, so a scene written by an older gautoao (or by hand, for a test) still
loads: what it lacks reads as unknown. Scenes from before ``schema_version`` carry ``version``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from pydantic import AliasChoices, BaseModel, ConfigDict, Field

from ..records import StageRecord
from ..truth import GroundTruthInfo
from ..types import Intrinsics

Matrix = list[list[float]]
SCENE_FORMAT = 1


class Rasterizer(BaseModel):
    """How the Gaussians were rasterised while fitted (queries render them the same way)."""

    model_config = ConfigDict(extra="forbid")

    rasterize_mode: str
    eps2d: float


class FitRecord(BaseModel):
    """The fit's length and its last loss points and densification events."""

    model_config = ConfigDict(extra="forbid")

    steps: int = 0
    history: list[dict[str, Any]] = Field(default_factory=list)
    densify: list[dict[str, Any]] = Field(default_factory=list)


class SceneMeta(StageRecord):
    """meta.json of a scene folder."""

    model_config = ConfigDict(extra="ignore")  # keys of older scenes that are no longer written
    FILE: ClassVar[str] = "meta.json"
    SCHEMA: ClassVar[int] = SCENE_FORMAT
    REBUILD: ClassVar[str] = "re-run the reconstruct stage"

    schema_version: int = Field(default=SCENE_FORMAT, validation_alias=AliasChoices("schema_version", "version"))
    format: str = "gautoao-scene"
    frame: str = Field(default="", description="What the scene's frame is: E, or a pose estimator's object frame.")
    pose_source: dict[str, Any] | None = Field(default=None, description="Estimator and source capture of the poses.")
    n_gaussians: int | None = None
    extent_m: float | None = None
    capture: str = Field(default="", description="The capture folder the scene was built from.")
    frames_used: list[str] = Field(default_factory=list, description="Names of the capture frames fitted.")
    frame_indices: list[int] = Field(default_factory=list)
    frames_excluded: list[dict[str, Any]] = Field(default_factory=list, description="{index, name, reason} each.")
    T_E_C: list[Matrix] = Field(default_factory=list, description="(V, 4, 4) the fitted views' camera poses in E.")
    pose_refinement: dict[str, Any] = Field(default_factory=dict)
    pose_orthonormalisation: dict[str, float] = Field(default_factory=dict)
    intrinsics: Intrinsics | None = Field(default=None, description="The capture's colour intrinsics.")
    fit_size: list[int] | None = Field(default=None, description="[width, height] the fit rendered at.")
    ground_truth: GroundTruthInfo | None = Field(default=None, validation_alias=AliasChoices("ground_truth", "labels_info"),
                                                 description="The capture's labels.json, if any.")
    shading: dict[str, Any] | None = None
    rasterizer: Rasterizer | None = Field(default=None, description=(
        "None: a scene from before the record (fitted with LEGACY_RASTERIZER), or a splatter without the options."))
    T_W_C: Matrix | None = None
    camera_correction: Matrix | None = Field(default=None, description="(4, 4) learned extrinsic correction, applied "
                                             "to every view: T_E_C @ camera_correction.")
    camera_correction_summary: dict[str, float] | None = None
    fit: FitRecord = Field(default_factory=FitRecord)
    lifting: dict[str, Any] = Field(default_factory=dict)
    config: dict[str, Any] | None = None
    versions: dict[str, str] = Field(default_factory=dict)
    timings_s: dict[str, float] = Field(default_factory=dict)
    files_bytes: dict[str, int] = Field(default_factory=dict)

    def correction(self) -> np.ndarray | None:
        """(4, 4) float64 camera correction, or None."""
        return None if self.camera_correction is None else np.asarray(self.camera_correction, np.float64)
