"""Options of the preprocess stage."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, model_validator

from ..components import FeatureExtractorRef, SegmenterRef


class IsolationOptions(BaseModel):
    """How the held object and gripper are separated from everything static in the world."""

    model_config = ConfigDict(extra="forbid")

    center_E: list[float] = Field([0.0, 0.0, 0.1], min_length=3, max_length=3, description=(
        "Centre of the held object in the end-effector frame E (m); projected into each image as the segmenter's "
        "point prompt and used as the centre of the depth window."))
    radius_m: float = Field(0.3, gt=0, description=(
        "Depth window radius (m): pixels whose back-projected point lies farther than this from center_E (in E) "
        "are background; the default fits objects up to about 50 cm long."))
    min_inside: float = Field(0.6, ge=0, le=1, description=(
        "A 'whole'-level mask belongs to the held object when at least this fraction of its valid-depth pixels "
        "lies inside the depth window."))
    min_part_overlap: float = Field(0.5, ge=0, le=1, description=(
        "A subpart/part mask is kept when at least this fraction of it lies inside the object mask."))
    prompt_point: list[float] | None = Field(None, min_length=2, max_length=2, description=(
        "Fixed point prompt (u, v) in pixels; null = project center_E with T_W_E and T_W_C."))
    prompt_box: list[float] | None = Field(None, min_length=4, max_length=4, description=(
        "Fixed box prompt (x0, y0, x1, y1) in pixels; pixels outside it are background. null = none."))


class PreprocessConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    segmenter: SegmenterRef = Field(default_factory=lambda: SegmenterRef(plugin="sim-sam"),
                                    description="Three-level mask generator (SAM or its simulation).")
    clip: FeatureExtractorRef = Field(default_factory=lambda: FeatureExtractorRef(plugin="sim-clip"),
                                      description="Language-aligned per-mask image encoder (CLIP family).")
    dino: FeatureExtractorRef = Field(default_factory=lambda: FeatureExtractorRef(plugin="sim-dino"),
                                      description="Dense self-supervised features (DINO family).")
    theta_d: float = Field(0.5, ge=0.0, le=1.0, description=(
        "Depth-coverage threshold theta_d: a mask is kept only if R_d = (mask pixels with valid depth) / "
        "(mask pixels) >= theta_d."))
    min_mask_pixels: int = Field(20, ge=1, description="Masks smaller than this (pixels) are dropped as noise.")
    feature_stride: int = Field(2, ge=1, le=16, description=(
        "Feature maps are stored at the image size divided by this integer (2: 320x240 -> 160x120)."))
    mask_stride: int = Field(1, ge=1, le=16, description=(
        "The masks' index maps are stored at the image size divided by this integer (a divisor of feature_stride); "
        "finer than the features, lifting gives each feature pixel each mask's share of its area."))
    dino_pca_dim: int | None = Field(64, ge=1, description=(
        "Store DINO features projected on this many principal components (fitted once per capture on a few "
        "frames); null = keep the model's full dimension (384 for ViT-S: ~6x the disk and lifting cost)."))
    pca_frames: int = Field(8, ge=1, description="Frames (evenly spaced) the DINO principal components are fitted on.")
    isolation: IsolationOptions = Field(default_factory=IsolationOptions, description="Object isolation.")
    blas_threads: int = Field(1, ge=0, description=(
        "Threads of numpy's BLAS while preprocessing (0 = one per core). Its products here are small; beside other "
        "work a second thread's spinning cost the stage 4x (docs/results.md)."))

    @model_validator(mode="after")
    def _mask_stride_divides(self) -> PreprocessConfig:
        if self.feature_stride % self.mask_stride:
            raise ValueError(f"mask_stride {self.mask_stride} must divide feature_stride {self.feature_stride} "
                             "(e.g. 1, or feature_stride itself)")
        return self
