"""Options of the reconstruct stage."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from ..components import SplatterRef


class ReconstructConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    splatter: SplatterRef = Field(default_factory=lambda: SplatterRef(plugin="cpu"),
                                  description="Gaussian rasteriser backend (cpu, torch-ref, gsplat).")
    iterations: int = Field(600, ge=1, description="Optimisation steps of the RGB-D fit.")
