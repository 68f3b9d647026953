"""Options of the preprocess stage."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from ..components import FeatureExtractorRef, SegmenterRef


class PreprocessConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    segmenter: SegmenterRef = Field(default_factory=lambda: SegmenterRef(plugin="sim-sam"),
                                    description="Three-level mask generator (SAM or its simulation).")
    clip: FeatureExtractorRef = Field(default_factory=lambda: FeatureExtractorRef(plugin="sim-clip"),
                                      description="Language-aligned per-mask image encoder (CLIP family).")
    dino: FeatureExtractorRef = Field(default_factory=lambda: FeatureExtractorRef(plugin="sim-dino"),
                                      description="Dense self-supervised features (DINO family).")
    theta_d: float = Field(0.5, ge=0.0, le=1.0, description=(
        "Depth-coverage threshold: a mask is kept only if (mask pixels with valid depth) / (mask pixels) >= theta_d."))
