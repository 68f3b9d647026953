"""Built-in plugin module 'realsense': an Intel RealSense RGB-D camera (pyrealsense2).

Colour plus depth aligned to colour; intrinsics, distortion and depth scale are read from the
device (or the recording). Depth post-filters run on the depth stream before alignment. A
recording (``.db3`` from SDK 2.59, or an older ``.bag``) can stand in for the device via
``playback``; it plays once, every frame, not in real time.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field

from gautoao_core.hookspec import hookimpl
from gautoao_core.registry import ComponentSpec, PluginOptions, lazy

VisualPreset = Literal["default", "hand", "high_accuracy", "high_density", "medium_density",
                       "remove_ir_pattern", "edge_enhancement", "custom"]


class RealSenseOptions(PluginOptions):
    serial: str = Field("", description="Serial number of the camera to open; empty = the only attached one.")
    playback: Path | None = Field(None, description=(
        "Play this recording (.db3 or .bag) instead of a device; relative to the working directory."))
    width: int = Field(640, ge=1, description="Colour (and depth) width, px.")
    height: int = Field(480, ge=1, description="Colour (and depth) height, px.")
    fps: int = Field(30, ge=1, description="Frame rate of both streams, Hz.")
    depth_width: int | None = Field(None, ge=1, description="Depth stream width if it differs from colour (null = width).")
    depth_height: int | None = Field(None, ge=1, description="Depth stream height (null = height).")
    visual_preset: VisualPreset | None = Field("high_accuracy", description=(
        "D400 depth visual preset; null leaves the device's current setting. Ignored in playback."))
    emitter_enabled: bool | None = Field(None, description="Switch the IR projector on/off; null = device default.")
    laser_power: float | None = Field(None, ge=0, description="IR projector power, mW; null = device default.")
    spatial_filter: bool = Field(True, description="Edge-preserving spatial smoothing of depth (in disparity space).")
    spatial_magnitude: int = Field(2, ge=1, le=5, description="Spatial filter iterations.")
    spatial_alpha: float = Field(0.5, ge=0.25, le=1.0, description="Spatial filter smoothing alpha (1 = none).")
    spatial_delta: float = Field(20.0, ge=1, le=50, description="Spatial filter step-size threshold (depth units).")
    spatial_holes_fill: int = Field(0, ge=0, le=5, description="Spatial filter hole filling (0 = off ... 5 = unlimited).")
    temporal_filter: bool = Field(False, description=(
        "Temporal smoothing across frames; off by default because consecutive kept frames are different poses."))
    temporal_alpha: float = Field(0.4, ge=0.0, le=1.0, description="Temporal filter alpha.")
    temporal_delta: float = Field(20.0, ge=1, le=100, description="Temporal filter step-size threshold.")
    temporal_persistence: int = Field(3, ge=0, le=8, description="Temporal filter persistency mode (0 = off ... 8 = always).")
    hole_filling: Literal[0, 1, 2] | None = Field(None, description=(
        "Hole-filling filter mode: 0 fill from left, 1 farthest around, 2 nearest around; null = off."))
    warmup_frames: int = Field(30, ge=0, description="Frames discarded after start so auto exposure settles (live only).")
    drain_queue: bool = Field(True, description=(
        "Live only: drop frames queued before read() is called so the frame returned was exposed after the call."))
    sync_tol_s: float | None = Field(None, gt=0, description=(
        "Colour and depth must be stamped within this (s); null = half a frame period. Unmatched sets are skipped."))


def _check() -> str | None:
    import importlib.util

    if importlib.util.find_spec("pyrealsense2") is None:
        return "the optional package 'pyrealsense2' is not installed; run: pip install 'gautoao[realsense]'"
    return None


@hookimpl
def gautoao_components():
    return [ComponentSpec(kind="camera", name="realsense", options=RealSenseOptions, factory=lazy("gautoao_plugins.realsense.camera:RealSenseCamera"),
                          summary="Intel RealSense D400 colour + aligned depth, or a recording (.db3/.bag)",
                          check=_check)]
