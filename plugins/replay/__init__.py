"""Built-in plugin module 'replay': a capture folder played back as a camera and an arm.

Camera ``replay`` delivers the recorded frames (RGB, depth, labels, camera timestamps) and the
recorded intrinsics, depth scale, serial and T_W_C. Arm ``replay`` accepts the trajectory the
capture was made with and reports the recorded T_W_E, joints and arm timestamps.

Used together on the same folder, the camera follows the arm: after the arm moved to the target of
recorded frame i, the camera delivers frame i; at a target the capture has no frame for (a pose
dropped when it was made), the camera times out, so the loop drops that pose again. A re-run of
``gautoao capture`` with both replay plugins therefore writes the same images, depth, poses and
device timestamps, bit for bit (host-clock fields such as ``t_host_pose`` differ). Used alone, the
camera delivers the frames in order.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field

from gautoao_core.hookspec import hookimpl
from gautoao_core.registry import ComponentSpec, PluginOptions, lazy


class ReplayCameraOptions(PluginOptions):
    path: Path = Field(Path("capture"), description="Capture folder to play back (as written by `gautoao capture`).")
    loop: bool = Field(False, description="Start again at frame 0 after the last frame (else reads time out).")
    follow_arm: bool = Field(True, description=(
        "When a replay arm on the same folder is connected, deliver the frame recorded at the arm's current pose."))


class ReplayArmOptions(PluginOptions):
    path: Path = Field(Path("capture"), description="Capture folder whose recorded arm poses are played back.")
    limit_deg: float = Field(720.0, gt=0, description="Symmetric joint limit reported to the capture loop, degrees.")
    match_tol_rad: float = Field(1e-6, gt=0, description="A move target matches a recorded pose within this, radians.")


@hookimpl
def gautoao_components():
    return [
        ComponentSpec(kind="camera", name="replay", options=ReplayCameraOptions, factory=lazy("gautoao_plugins.replay.devices:ReplayCamera"),
                      summary="plays back the frames of a capture folder"),
        ComponentSpec(kind="arm", name="replay", options=ReplayArmOptions, factory=lazy("gautoao_plugins.replay.devices:ReplayArm"),
                      summary="plays back the recorded arm poses of a capture folder"),
    ]
