"""The simulated scene and the process-local world registry shared by the sim camera and arm.

Scene: a two-finger gripper rigid in the end-effector frame E, holding an object of the library
at the grasp pose ``T_E_O``; a background static in the world frame W (table top at z = 0, a
wall, a robot base and a few clutter objects including a vase); a directional light fixed in W.
The arm's links are not modelled (they are outside the view behind the gripper).

World registry: a sim camera and a sim arm with the same ``world`` option (default ``"default"``)
share one :class:`World`, so the camera renders the object where the arm really holds it (its
*true* pose, without the reporting noise). A world exists per process; it is created on first
use and forgotten with :func:`reset_worlds`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from . import mesh as M
from .kinematics import DHChain
from .mesh import Material, Mesh
from .objects import BACKGROUND_LABEL, GRIPPER_LABEL, SimObject

if TYPE_CHECKING:
    from .arm import SimArm

#: Joints (degrees) of the sim arm's home pose: TCP at about (0.32, -0.11, 0.34) m, tool z along +x
#: (horizontal), so the wrist joint spins the held object about a horizontal axis.
HOME_DEG = (0.0, -70.0, -145.0, 35.0, 90.0, 0.0)
#: Direction towards the light in W (from above, in front, to the left of the camera).
LIGHT_DIR_W = np.array([-0.35, -0.65, 0.70]) / np.linalg.norm([-0.35, -0.65, 0.70])
#: Distance from the flange to the TCP (between the finger pads), metres (a 2F-85-like gripper).
TCP_OFFSET = 0.145


#: The coupling: a cylinder (radius, length) from the flange along +z of E.
COUPLING = (0.037, 0.04)


def gripper_boxes(width: float) -> list[tuple[tuple[float, float, float], tuple[float, float, float], bool]]:
    """The palm, fingers and pads of the gripper open to ``width`` (m): (size, centre in E, is_pad)."""
    boxes = [((0.09 + width * 0.4, 0.065, 0.07), (0.0, 0.0, -0.07), False)]
    for sign in (-1.0, 1.0):
        x = sign * (width / 2 + 0.006)
        boxes.append(((0.012, 0.024, 0.04), (x + sign * 0.003, 0.0, -0.03), False))
        boxes.append(((0.005, 0.022, 0.032), (sign * (width / 2 + 0.0025), 0.0, -0.012), True))
    return boxes


def gripper_mesh(width: float, materials_offset: int) -> tuple[Mesh, list[Material]]:
    """Two-finger gripper in frame E, open to ``width`` (m): coupling, palm, two fingers with pads."""
    mats = [Material((0.20, 0.21, 0.23), (0.30, 0.31, 0.33), "noise", 80.0, specular=0.4),  # anodised body
            Material((0.05, 0.05, 0.05), (0.10, 0.10, 0.10), "speckle", 300.0)]             # rubber pads
    body, pad = materials_offset, materials_offset + 1
    g = GRIPPER_LABEL
    parts = [M.cylinder(*COUPLING, 24, g, body, M.pose(t=(0, 0, -TCP_OFFSET)))]
    parts += [M.box(size, g, pad if is_pad else body, M.pose(t=centre), subdiv=1 if is_pad or i else 2)
              for i, (size, centre, is_pad) in enumerate(gripper_boxes(width))]
    return M.merge(parts), mats


def gripper_tool_model(width: float) -> dict[str, object]:
    """The gripper's geometry in E (gautoao_core.query.gripper format): its boxes, the coupling's
    bounding box, and the grasp gap between the pads. What the sim arm reports as its tool model."""
    r, length = COUPLING
    boxes = [((2 * r, 2 * r, length), (0.0, 0.0, -TCP_OFFSET + length / 2))]
    boxes += [(size, centre) for size, centre, _ in gripper_boxes(width)]
    pad_size, pad_centre, _ = gripper_boxes(width)[-1]  # the space between the two pads is the grasp
    gap = [((width, pad_size[1], pad_size[2]), (0.0, 0.0, pad_centre[2]))]
    as_list = lambda bs: [{"T_E_B": M.pose(t=c).tolist(), "size": list(sz)} for sz, c in bs]  # noqa: E731
    return {"frame": "E", "source": f"sim gripper open to {width * 1000:.1f} mm", "boxes": as_list(boxes),
            "grasp": as_list(gap)}


def background_mesh(materials_offset: int, clutter: bool = True) -> tuple[Mesh, list[Material]]:
    """Static world geometry in W (all label 0)."""
    mats = [Material((0.66, 0.50, 0.33), (0.50, 0.35, 0.22), "grain", 18.0, (1, 0, 0)),            # table
            Material((0.80, 0.79, 0.74), (0.70, 0.70, 0.66), "noise", 6.0),                         # wall
            Material((0.25, 0.42, 0.62), (0.85, 0.85, 0.82), "stripes", 30.0, (0, 0, 1), specular=0.5),  # vase
            Material((0.70, 0.55, 0.35), (0.60, 0.45, 0.28), "speckle", 120.0),                     # cardboard
            Material((0.65, 0.12, 0.10), (0.85, 0.80, 0.70), "stripes", 25.0, (1, 0, 0)),           # books
            Material((0.55, 0.57, 0.60), (0.45, 0.47, 0.50), "noise", 20.0, specular=0.3),          # robot base
            Material((0.30, 0.60, 0.35), (0.25, 0.50, 0.30), "noise", 60.0)]                        # green cup
    o = materials_offset
    b = BACKGROUND_LABEL
    parts = [M.plane((2.4, 2.4), b, o + 0, M.pose(t=(0.4, -0.4, 0.0)), subdiv=6),
             M.plane((2.4, 1.6), b, o + 1, M.pose(M.rot_x(np.pi / 2), (0.4, 0.55, 0.8)), subdiv=6),
             M.cylinder(0.075, 0.1, 32, b, o + 5, rings=2)]
    if clutter:
        parts += [
            M.lathe(np.array([[0.04, 0], [0.055, 0.06], [0.045, 0.16], [0.028, 0.22], [0.034, 0.25]]), 28, b, o + 2,
                    M.pose(t=(0.62, 0.30, 0.0)), cap_end=False),
            M.box((0.16, 0.12, 0.11), b, o + 3, M.pose(M.rot_z(0.4), (0.25, 0.33, 0.055)), subdiv=2),
            M.box((0.22, 0.15, 0.05), b, o + 4, M.pose(M.rot_z(-0.2), (0.85, 0.22, 0.025)), subdiv=2),
            M.cylinder(0.035, 0.09, 20, b, o + 6, M.pose(t=(0.45, 0.40, 0.0))),
        ]
    return M.merge(parts), mats


@dataclass
class Scene:
    """Object + gripper (rigid in E) and background (static in W), with one material table.

    ``dynamic``: object and gripper in frame E; ``static``: background in W. Triangle ``material``
    values index :attr:`materials`.
    """

    obj: SimObject
    T_E_O: np.ndarray
    dynamic: Mesh
    static: Mesh
    materials: list[Material]
    light_dir_W: np.ndarray = field(default_factory=lambda: LIGHT_DIR_W.copy())

    @classmethod
    def build(cls, obj: SimObject, T_E_O: np.ndarray, clutter: bool = True) -> Scene:
        mats: list[Material] = list(obj.materials)
        obj_E = obj.mesh.transformed(T_E_O)
        grip, grip_mats = gripper_mesh(obj.grasp_width, len(mats))
        mats += grip_mats
        bg, bg_mats = background_mesh(len(mats), clutter=clutter)
        mats += bg_mats
        return cls(obj, np.asarray(T_E_O, np.float64), M.merge([obj_E, grip]), bg, mats)

    def object_centre_E(self) -> np.ndarray:
        lo, hi = self.dynamic.select(set(range(10, 256))).bounds()
        return (lo + hi) / 2

    def object_radius(self) -> float:
        lo, hi = self.dynamic.select(set(range(10, 256))).bounds()
        return float(np.linalg.norm(hi - lo) / 2)


def home_joints() -> np.ndarray:
    return np.radians(np.array(HOME_DEG))


@dataclass
class World:
    """Shared state of one simulated world: the arm holding the object and a simulated clock (s)."""

    name: str
    arm: SimArm | None = None
    clock: float = 0.0
    #: the scene of the world's camera (its gripper is the one the arm holds the object with)
    scene: Scene | None = None

    def true_T_W_E(self) -> np.ndarray:
        """Where the end-effector really is: the attached arm's true pose, else the home pose."""
        if self.arm is not None:
            return self.arm.true_T_W_E()
        return DHChain(tcp_offset=TCP_OFFSET).fk(home_joints())

    def advance(self, seconds: float) -> None:
        self.clock += float(seconds)


_WORLDS: dict[str, World] = {}


def get_world(name: str) -> World:
    """The process-local world named ``name`` (created on first use)."""
    if name not in _WORLDS:
        _WORLDS[name] = World(name)
    return _WORLDS[name]


def reset_worlds() -> None:
    """Forget every world (tests)."""
    _WORLDS.clear()
