"""Built-in plugin module 'ur_rtde': a Universal Robots arm over RTDE (the ur-rtde package).

State from ``RTDEReceiveInterface`` (``getActualTCPPose`` axis-angle -> T_W_E, ``getActualQ``);
motion with ``RTDEControlInterface.moveJ`` under speed/acceleration caps, after every target was
checked against joint limits, a per-move step limit and a workspace box for the TCP (predicted
along the joint path with the arm's forward kinematics). ``dry_run`` prints the planned motions and
never opens the control interface. Protective stop, emergency stop, a non-normal safety mode or a
lost connection raise ArmFaultError saying what to do.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from gautoao_core.hookspec import hookimpl
from gautoao_core.registry import ComponentSpec, PluginOptions, lazy

UrModel = Literal["ur3", "ur3e", "ur5", "ur5e", "ur10", "ur10e"]


class UrRtdeOptions(PluginOptions):
    host: str = Field("192.168.1.10", description="IP address of the robot controller (RTDE port 30004).")
    model: UrModel = Field("ur3", description="Arm model; its kinematics predict the TCP for the workspace check.")
    frequency: float = Field(-1.0, description="RTDE update rate, Hz; -1 = the controller's default (125 CB3, 500 e-Series).")
    dry_run: bool = Field(False, description=(
        "Print each planned motion and do not move; the control interface is never opened."))
    max_speed: float = Field(0.5, gt=0, le=3.14, description="Joint speed cap, rad/s; faster requests are clamped.")
    max_acceleration: float = Field(1.0, gt=0, le=10.0, description="Joint acceleration cap, rad/s^2.")
    joint_lower_deg: list[float] = Field([-360.0] * 6, min_length=6, max_length=6, description=(
        "Lower joint limits, degrees (base, shoulder, elbow, wrist 1, wrist 2, wrist 3)."))
    joint_upper_deg: list[float] = Field([360.0] * 6, min_length=6, max_length=6, description="Upper joint limits, degrees.")
    max_step_deg: float = Field(180.0, gt=0, description="Largest change of any joint in one move, degrees.")
    workspace_min: list[float] = Field([-0.5, -0.5, 0.02], min_length=3, max_length=3, description=(
        "Lower corner [x, y, z] of the box the TCP must stay in, metres, robot base frame."))
    workspace_max: list[float] = Field([0.5, 0.5, 0.6], min_length=3, max_length=3, description="Upper corner of the TCP box, metres.")
    path_samples: int = Field(20, ge=2, description="Points along each joint-space move at which the TCP is checked.")
    stale_s: float = Field(1.0, gt=0, description="State older than this (no new RTDE packet), s, counts as a lost connection.")
    connect_timeout_s: float = Field(5.0, gt=0, description="Wait this long for the first RTDE state after connecting, s.")

    @model_validator(mode="after")
    def _ordered(self) -> UrRtdeOptions:
        for name, lo, hi in (("joint", self.joint_lower_deg, self.joint_upper_deg),
                             ("workspace", self.workspace_min, self.workspace_max)):
            bad = [i for i, (a, b) in enumerate(zip(lo, hi, strict=True)) if a >= b]
            if bad:
                raise ValueError(f"{name} lower bound must be below the upper bound (index {bad[0]})")
        return self


def _check() -> str | None:
    import importlib.util

    if importlib.util.find_spec("rtde_receive") is None or importlib.util.find_spec("rtde_control") is None:
        return "the optional package 'ur-rtde' is not installed; run: pip install 'gautoao[ur]'"
    return None


@hookimpl
def gautoao_components():
    return [ComponentSpec(kind="arm", name="ur_rtde", options=UrRtdeOptions, factory=lazy("gautoao_plugins.ur_rtde.arm:UrRtdeArm"),
                          summary="Universal Robots arm over RTDE (ur-rtde): limits, workspace box, dry run",
                          check=_check)]
