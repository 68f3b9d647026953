"""Options of the query stage."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from ..components import PartSelectorRef
from .engine import TwoStageOptions


class TaskSpec(BaseModel):
    model_config = ConfigDict(extra="forbid")
    task: str = Field(description="What the robot must do with the object, e.g. 'put it into the vase'.")
    part: str | None = Field(None, description="Forced part (skips the part selectors); null = ask them.")


class QueryConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    object: str | None = Field(None, description="Object phrase; null = the capture's labels.json description.")
    tasks: list[TaskSpec] | None = Field(None, description=(
        "Tasks to answer, one result folder each; null = the tasks listed in the capture's labels.json."))
    part_selectors: list[PartSelectorRef] = Field(
        default_factory=lambda: [PartSelectorRef(plugin="expert")],
        description="Part selectors tried in order (a fallback chain) until one gives a valid answer.")
    mode: Literal["gautoao", "langsplat"] = Field("gautoao", description=(
        "gautoao: two-stage query (object at the coarse level, DINO mask + flood fill, part at the finest level); "
        "langsplat: one query at the level with the highest relevancy (the baseline)."))
    two_stage: TwoStageOptions = Field(default_factory=TwoStageOptions, description="Thresholds of the two-stage query.")
    threads: int = Field(1, ge=0, description=(
        "Threads an answer runs on (torch, numba, BLAS), restored afterwards; 0 = the process's own settings. "
        "A query's steps are too small to share across threads."))
    heatmap_views: int = Field(3, ge=0, description="Capture views rendered as relevancy heat maps per task.")
    heatmap_width: int = Field(320, ge=16, description="Width (px) of the heat-map renders (height follows the camera).")
    eval_sampling: Literal["area", "point"] = Field("area", description=(
        "How gautoao eval rasterises its maps and its 3D truth's visibility: area = as fitted (antialiased); "
        "point = classic (no opacity scaling): a sub-pixel part keeps its opacity on its pixel."))
