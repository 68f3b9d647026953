"""The object library: procedurally built, textured objects of realistic size with named parts.

Every object is built in its own frame O: the origin is the grasp point (the point between the
gripper's finger pads), +z runs along the object away from the gripper and the fingers close
along x, so ``grasp_width`` is the object's width along x at the origin. Part k of an object
renders with label ``10 + k`` (:data:`PART_LABEL_BASE`). Sizes are in metres and follow real
objects (a 33 cm bouquet, a 9.5 cm mug, a 33 cm claw hammer, ...).

Appearance is deliberately not a give-away: stems and leaves share one green, a mug's handle has
the body's glaze, a screwdriver's shaft and tip are the same steel, the spray bottle's trigger and
nozzle the same white plastic; and every part carries a procedural texture (noise, stripes, wood
grain, speckle) so colour varies within a part.

Add an object by writing a builder ``def _build_x() -> SimObject`` and listing it in
:data:`BUILDERS`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from gautoao_core.truth import BACKGROUND as BACKGROUND_LABEL
from gautoao_core.truth import GRIPPER as GRIPPER_LABEL
from gautoao_core.truth import PART_BASE as PART_LABEL_BASE

from . import mesh as M
from .mesh import Material, Mesh

#: Evaluation classes (labels.json ``class``; docs/evaluation.md): the gripper holds a part that a task
#: asks for; a one-colour object with a band a few millimetres wide; a part thinner than two pixels
#: at the capture resolution; parts apart from the grasp, each with its own look.
CLASSES = ("touching", "thin", "tiny", "separated")


@dataclass
class SimObject:
    """One object: its mesh in frame O, part names, synonyms and tasks (the labels.json content)."""

    name: str
    description: str
    parts: list[str]
    synonyms: dict[str, list[str]]
    tasks: list[dict[str, str]]
    mesh: Mesh
    materials: list[Material]
    grasp_width: float
    #: evaluation class, one of :data:`CLASSES`
    klass: str = "separated"
    extra: dict[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.klass not in CLASSES:
            raise ValueError(f"{self.name}: class '{self.klass}' is not one of {CLASSES}")

    def label_of(self, part: str) -> int:
        return PART_LABEL_BASE + self.parts.index(part)

    def labels_info(self) -> dict[str, object]:
        """The ``labels.json`` content (see docs/capture-format.md)."""
        return {
            "object": self.name,
            "description": self.description,
            "parts": {str(PART_LABEL_BASE + k): p for k, p in enumerate(self.parts)},
            "synonyms": {p: list(self.synonyms.get(p, [])) for p in self.parts},
            "tasks": [dict(t) for t in self.tasks],
            "class": self.klass,
            "labels": {str(BACKGROUND_LABEL): "background", str(GRIPPER_LABEL): "gripper"},
            "source": "simulation (gautoao_plugins.sim)",
        }


class _Mats:
    """Collects materials and hands out their indices."""

    def __init__(self) -> None:
        self.items: list[Material] = []

    def add(self, m: Material) -> int:
        self.items.append(m)
        return len(self.items) - 1


# ----------------------------------------------------------------------------- builders
def _build_sunflowers() -> SimObject:
    rng = np.random.default_rng(7)  # fixed: the object's shape is part of its definition
    mats = _Mats()
    green = mats.add(Material((0.22, 0.42, 0.12), (0.30, 0.52, 0.16), "stripes", 120.0, (0, 0, 1)))
    leaf_green = mats.add(Material((0.22, 0.42, 0.12), (0.16, 0.33, 0.09), "grain", 90.0, (1, 0, 0)))
    petal = mats.add(Material((0.98, 0.78, 0.10), (0.92, 0.55, 0.05), "noise", 60.0))
    centre = mats.add(Material((0.30, 0.17, 0.06), (0.12, 0.07, 0.03), "speckle", 400.0))
    B, S, L = PART_LABEL_BASE + 0, PART_LABEL_BASE + 1, PART_LABEL_BASE + 2
    parts: list[Mesh] = []
    n = 5
    tops = []
    for i in range(n):
        phi = 2 * np.pi * i / n + rng.uniform(-0.3, 0.3)
        base = np.array([0.008 * np.cos(phi), 0.008 * np.sin(phi), -0.06])
        spread = rng.uniform(0.035, 0.06)
        top = np.array([spread * np.cos(phi), spread * np.sin(phi), rng.uniform(0.26, 0.31)])
        parts.append(M.tube(base, top, 0.0042, 8, S, green))
        tops.append((top, top - base))
    for top, d in tops:
        d = d / np.linalg.norm(d)
        # Blossoms face outwards and forwards, so the wrist rotation shows faces and backs.
        outward = np.array([d[0], d[1], 0.0])
        face = d + 1.6 * outward / (np.linalg.norm(outward) + 1e-9)
        R = M.align_z(face)
        T = M.pose(R, top + 0.012 * R[:, 2])
        parts.append(M.ellipsoid((0.022, 0.022, 0.008), B, centre, T, segments=16, rings=6))
        for k in range(14):
            a = 2 * np.pi * k / 14 + rng.uniform(-0.05, 0.05)
            Rp = R @ M.rot_z(a)
            cp = top + 0.012 * R[:, 2] + Rp[:, 0] * 0.036
            parts.append(M.ellipsoid((0.017, 0.0065, 0.0015), B, petal, M.pose(Rp @ M.rot_y(-0.15), cp),
                                     segments=8, rings=4))
    for j in range(4):
        s = j % n
        top, d = tops[s]
        t = 0.35 + 0.12 * j
        base = np.array([0.008, 0.0, -0.06]) * 0 + (top - d) + t * d
        phi = np.arctan2(top[1], top[0]) + (0.9 if j % 2 else -0.9)
        R = M.rot_z(phi) @ M.rot_y(-0.5)
        parts.append(M.leaf(0.085, 0.036, L, leaf_green, M.pose(R, base)))
    return SimObject(
        name="sunflowers", description="a bouquet of sunflowers",
        parts=["blossoms", "stems", "leaves"],
        synonyms={"blossoms": ["blossom", "flowers", "flower heads", "sunflower heads", "petals"],
                  "stems": ["stem", "stalks", "stalk"], "leaves": ["leaf", "foliage"]},
        tasks=[{"task": "enjoy it", "part": "blossoms"}, {"task": "put it into the vase", "part": "stems"},
               {"task": "smell the flowers", "part": "blossoms"}],
        mesh=M.merge(parts), materials=mats.items, grasp_width=0.03, klass="separated")


def _build_mug() -> SimObject:
    mats = _Mats()
    glaze = mats.add(Material((0.93, 0.92, 0.88), (0.62, 0.70, 0.86), "stripes", 30.0, (0, 0, 1), specular=0.5))
    handle_glaze = mats.add(Material((0.93, 0.92, 0.88), (0.85, 0.84, 0.80), "noise", 80.0, specular=0.5))
    inside = mats.add(Material((0.42, 0.26, 0.14), (0.30, 0.18, 0.10), "noise", 150.0))
    Bd, H = PART_LABEL_BASE + 0, PART_LABEL_BASE + 1
    z0 = -0.02  # fingers pinch the body near its bottom
    outer = M.lathe(np.array([[0.041, z0], [0.041, z0 + 0.095], [0.0375, z0 + 0.095]]), 32, Bd, glaze,
                    cap_end=False)
    inner = M.lathe(np.array([[0.0375, z0 + 0.095], [0.0375, z0 + 0.008], [0.0, z0 + 0.008]]), 32, Bd, inside,
                    cap_start=False)
    handle = M.torus_arc(0.028, 0.0065, -1.35, 1.35, H, handle_glaze,
                         M.pose(M.rot_z(np.pi / 2), (0.0, 0.030, z0 + 0.05)), segments=18, sides=10)
    return SimObject(
        name="mug", description="a ceramic coffee mug", parts=["body", "handle"],
        synonyms={"body": ["cup", "opening", "container", "rim"], "handle": ["grip", "ear"]},
        tasks=[{"task": "pour coffee into it", "part": "body"}, {"task": "hand it to a person", "part": "handle"}],
        mesh=M.merge([outer, inner, handle]), materials=mats.items, grasp_width=0.082, klass="separated")


def _build_hammer() -> SimObject:
    mats = _Mats()
    wood = mats.add(Material((0.62, 0.42, 0.22), (0.45, 0.28, 0.13), "grain", 60.0, (0, 0, 1)))
    rubber = mats.add(Material((0.07, 0.07, 0.07), (0.14, 0.14, 0.15), "speckle", 300.0))
    steel = mats.add(Material((0.55, 0.56, 0.58), (0.40, 0.41, 0.44), "noise", 120.0, specular=0.9, shininess=60))
    Hd, Hn = PART_LABEL_BASE + 0, PART_LABEL_BASE + 1
    grip = M.cylinder(0.016, 0.14, 20, Hn, rubber, M.pose(t=(0, 0, -0.06)), rings=5)
    grip.vertices[:, 1] *= 0.75
    shaft = M.cylinder(0.014, 0.20, 20, Hn, wood, M.pose(t=(0, 0, 0.08)), rings=4, radius_end=0.012)
    shaft.vertices[:, 1] *= 0.75
    head = M.box((0.026, 0.032, 0.03), Hd, steel, M.pose(t=(0, 0, 0.29)), subdiv=2)
    face = M.cylinder(0.014, 0.045, 20, Hd, steel, M.pose(M.rot_x(-np.pi / 2), (0, 0.016, 0.29)))
    claw = M.box((0.022, 0.07, 0.012), Hd, steel, M.pose(M.rot_x(0.35), (0, -0.045, 0.285)), subdiv=2)
    return SimObject(
        name="hammer", description="a claw hammer", parts=["head", "handle"],
        synonyms={"head": ["hammer head", "striking face", "claw"], "handle": ["grip", "shaft", "haft"]},
        tasks=[{"task": "drive a nail", "part": "head"}, {"task": "hand it over", "part": "handle"}],
        mesh=M.merge([grip, shaft, head, face, claw]), materials=mats.items, grasp_width=0.032, klass="separated")


def _build_knife() -> SimObject:
    mats = _Mats()
    plastic = mats.add(Material((0.08, 0.08, 0.09), (0.18, 0.17, 0.16), "grain", 200.0, (0, 0, 1), specular=0.2))
    steel = mats.add(Material((0.72, 0.73, 0.75), (0.55, 0.56, 0.60), "stripes", 300.0, (0, 1, 0), specular=0.9,
                              shininess=80))
    Bl, Hn = PART_LABEL_BASE + 0, PART_LABEL_BASE + 1
    handle = M.box((0.014, 0.024, 0.115), Hn, plastic, M.pose(t=(0, 0, 0.0)), subdiv=3)
    # Blade: a thin wedge-shaped slab, 20 cm long, 3.2 cm high at the heel, pointed at the tip.
    L, Hh, th = 0.20, 0.032, 0.0018
    s = np.linspace(0, 1, 9)
    top = np.stack([np.zeros_like(s), np.full_like(s, 0.012) - 0.004 * s, 0.0575 + s * L], 1)
    bot = np.stack([np.zeros_like(s), 0.012 - Hh * (1 - s ** 2.2), 0.0575 + s * L], 1)
    faces_v = []
    for xoff in (-th / 2, th / 2):
        faces_v += [top + [xoff, 0, 0], bot + [xoff, 0, 0]]
    v = np.concatenate(faces_v)
    n = len(s)
    f = []
    for side, (t0, b0) in enumerate(((0, n), (2 * n, 3 * n))):
        for i in range(n - 1):
            tri = [(t0 + i, b0 + i, b0 + i + 1), (t0 + i, b0 + i + 1, t0 + i + 1)]
            f += tri if side else [t[::-1] for t in tri]
    for i in range(n - 1):  # spine and edge strips
        f += [(i, i + 1, 2 * n + i + 1), (i, 2 * n + i + 1, 2 * n + i)]
        f += [(n + i, 3 * n + i + 1, n + i + 1), (n + i, 3 * n + i, 3 * n + i + 1)]
    blade = Mesh(v, np.array(f, np.int32), np.full(len(f), Bl, np.uint8), np.full(len(f), steel, np.int32))
    bolster = M.box((0.016, 0.026, 0.008), Bl, steel, M.pose(t=(0, 0, 0.061)))
    return SimObject(
        name="knife", description="a kitchen knife", parts=["blade", "handle"],
        synonyms={"blade": ["edge", "cutting edge", "knife blade"], "handle": ["grip", "hilt"]},
        tasks=[{"task": "cut the bread", "part": "blade"}, {"task": "hand it over safely", "part": "handle"}],
        mesh=M.merge([handle, blade, bolster]), materials=mats.items, grasp_width=0.014, klass="separated")


def _build_screwdriver() -> SimObject:
    mats = _Mats()
    plastic = mats.add(Material((0.80, 0.10, 0.08), (0.95, 0.78, 0.10), "stripes", 35.0, (0, 0, 1), specular=0.3))
    steel = mats.add(Material((0.62, 0.63, 0.66), (0.50, 0.51, 0.55), "noise", 400.0, specular=0.9, shininess=70))
    Hn, Sh, Tp = PART_LABEL_BASE + 0, PART_LABEL_BASE + 1, PART_LABEL_BASE + 2
    z = np.linspace(-0.04, 0.07, 23)
    r = 0.0135 + 0.0012 * np.cos(z * 2 * np.pi / 0.012)  # finger ridges
    r[-3:] = [0.011, 0.008, 0.005]
    handle = M.lathe(np.stack([r, z], 1), 24, Hn, plastic)
    shaft = M.cylinder(0.003, 0.10, 10, Sh, steel, M.pose(t=(0, 0, 0.07)), rings=3)
    tip = M.cylinder(0.003, 0.016, 10, Tp, steel, M.pose(t=(0, 0, 0.17)), rings=4, radius_end=0.0012)
    tip.vertices[:, 1] *= np.where(tip.vertices[:, 2] > 0.175, 0.35, 1.0)  # flat-blade tip
    return SimObject(
        name="screwdriver", description="a flat-head screwdriver", parts=["handle", "shaft", "tip"],
        synonyms={"handle": ["grip"], "shaft": ["rod", "shank"], "tip": ["blade", "head", "bit", "point"]},
        tasks=[{"task": "tighten a screw", "part": "tip"}, {"task": "hand it over", "part": "handle"}],
        mesh=M.merge([handle, shaft, tip]), materials=mats.items, grasp_width=0.028, klass="separated")


def _build_spray_bottle() -> SimObject:
    mats = _Mats()
    blue = mats.add(Material((0.25, 0.50, 0.80), (0.40, 0.65, 0.90), "noise", 50.0, specular=0.6, shininess=40))
    white = mats.add(Material((0.90, 0.90, 0.88), (0.78, 0.78, 0.76), "speckle", 250.0, specular=0.2))
    cap = mats.add(Material((0.90, 0.90, 0.88), (0.20, 0.55, 0.30), "stripes", 150.0, (0, 0, 1)))
    Bd, Tr, Nz = PART_LABEL_BASE + 0, PART_LABEL_BASE + 1, PART_LABEL_BASE + 2
    prof = np.array([[0.036, -0.07], [0.040, -0.06], [0.040, 0.10], [0.030, 0.125], [0.015, 0.14], [0.015, 0.15]])
    body = M.lathe(prof, 28, Bd, blue)
    collar = M.cylinder(0.018, 0.015, 20, Bd, cap, M.pose(t=(0, 0, 0.148)))
    shroud = M.box((0.030, 0.075, 0.035), Bd, white, M.pose(t=(0, 0.018, 0.18)), subdiv=2)
    nozzle = M.cylinder(0.0075, 0.02, 14, Nz, white, M.pose(M.rot_x(-np.pi / 2), (0, 0.055, 0.185)), rings=3,
                        radius_end=0.006)
    trigger = M.box((0.014, 0.012, 0.045), Tr, white, M.pose(M.rot_x(0.35), (0, 0.043, 0.145)), subdiv=2)
    return SimObject(
        name="spray_bottle", description="a spray bottle", parts=["body", "trigger", "nozzle"],
        synonyms={"body": ["bottle", "container", "tank"], "trigger": ["lever", "handle"],
                  "nozzle": ["spout", "sprayer", "tip"]},
        tasks=[{"task": "refill it", "part": "body"}, {"task": "spray the plants", "part": "trigger"},
               {"task": "aim it at the window", "part": "nozzle"}],
        mesh=M.merge([body, collar, shroud, nozzle, trigger]), materials=mats.items, grasp_width=0.08, klass="separated")


# ----------------------------------------------------------------------------- hard cases
# Each builder below sets ``klass``. touching: the grasp (the origin of O) lies on a part that a task
# asks for, so that part meets the fingers; thin: every part shares one material and the asked-for
# band is 3 mm wide (about 2.3 px at 320x240, where the camera sees the object from about 0.4 m and a
# pixel spans 1.3 mm); tiny: the asked-for part is 0.7 or 1.5 mm across, under 1.2 px there.
def _build_padlock() -> SimObject:
    mats = _Mats()
    brass = mats.add(Material((0.78, 0.62, 0.25), (0.62, 0.47, 0.16), "noise", 90.0, specular=0.6, shininess=40))
    steel = mats.add(Material((0.70, 0.71, 0.73), (0.56, 0.57, 0.60), "noise", 200.0, specular=0.8, shininess=60))
    Bd, Sk = PART_LABEL_BASE + 0, PART_LABEL_BASE + 1
    body = M.box((0.018, 0.040, 0.036), Bd, brass, subdiv=3)  # the fingers close on the body's broad faces
    legs = [M.cylinder(0.0032, 0.012, 12, Sk, steel, M.pose(t=(0, y, 0.018)), rings=3) for y in (-0.0125, 0.0125)]
    bow = M.torus_arc(0.0125, 0.0032, 0.0, np.pi, Sk, steel, M.pose(M.rot_z(np.pi / 2), (0, 0, 0.030)),
                      segments=16, sides=10)
    return SimObject(
        name="padlock", description="a brass padlock", parts=["body", "shackle"],
        synonyms={"body": ["lock body", "case"], "shackle": ["loop", "hoop", "bow"]},
        tasks=[{"task": "hand it over", "part": "body"}, {"task": "unlock it with the key", "part": "body"},
               {"task": "hang it on the gate", "part": "shackle"}],
        mesh=M.merge([body, *legs, bow]), materials=mats.items, grasp_width=0.018, klass="touching")


def _build_flashlight() -> SimObject:
    mats = _Mats()
    red = mats.add(Material((0.62, 0.10, 0.08), (0.48, 0.07, 0.06), "stripes", 400.0, (0, 0, 1), specular=0.4))
    alu = mats.add(Material((0.74, 0.75, 0.77), (0.60, 0.61, 0.64), "noise", 150.0, specular=0.7, shininess=50))
    Bd, Hd = PART_LABEL_BASE + 0, PART_LABEL_BASE + 1
    body = M.cylinder(0.012, 0.063, 24, Bd, red, M.pose(t=(0, 0, -0.028)), rings=6)  # the grip, held mid-way
    head = M.cylinder(0.013, 0.032, 24, Hd, alu, M.pose(t=(0, 0, 0.035)), rings=4, radius_end=0.019)
    return SimObject(
        name="flashlight", description="a flashlight", parts=["body", "head"],
        synonyms={"body": ["barrel", "grip", "tube"], "head": ["lens", "bezel", "lamp"]},
        tasks=[{"task": "hold it", "part": "body"}, {"task": "hand it over", "part": "body"},
               {"task": "shine it at the wall", "part": "head"}],
        mesh=M.merge([body, head]), materials=mats.items, grasp_width=0.024, klass="touching")


def _build_pen() -> SimObject:
    mats = _Mats()
    blue = mats.add(Material((0.16, 0.30, 0.62), (0.18, 0.33, 0.66), "noise", 120.0, specular=0.3))  # one plastic
    Br, Cp, Cl = PART_LABEL_BASE + 0, PART_LABEL_BASE + 1, PART_LABEL_BASE + 2
    barrel = M.cylinder(0.005, 0.12, 16, Br, blue, M.pose(t=(0, 0, -0.03)), rings=6)
    cap = M.cylinder(0.0055, 0.05, 16, Cp, blue, M.pose(t=(0, 0, 0.09)), rings=3)
    clip = M.box((0.003, 0.0015, 0.04), Cl, blue, M.pose(t=(0, 0.0072, 0.116)), subdiv=2)  # 3 mm wide
    return SimObject(
        name="pen", description="a ballpoint pen", parts=["barrel", "cap", "clip"],
        synonyms={"barrel": ["body", "shaft"], "cap": ["lid", "top"], "clip": ["pocket clip"]},
        tasks=[{"task": "clip it to a pocket", "part": "clip"}, {"task": "take the cap off", "part": "cap"}],
        mesh=M.merge([barrel, cap, clip]), materials=mats.items, grasp_width=0.01, klass="thin")


def _build_jar() -> SimObject:
    mats = _Mats()
    white = mats.add(Material((0.88, 0.87, 0.84), (0.84, 0.83, 0.80), "noise", 90.0, specular=0.2))  # one plastic
    Bd, Sl, Ld = PART_LABEL_BASE + 0, PART_LABEL_BASE + 1, PART_LABEL_BASE + 2
    body = M.cylinder(0.022, 0.075, 32, Bd, white, M.pose(t=(0, 0, -0.025)), rings=4)
    seal = M.cylinder(0.0226, 0.003, 32, Sl, white, M.pose(t=(0, 0, 0.05)), rings=2)  # the tamper band: 3 mm
    lid = M.cylinder(0.023, 0.015, 32, Ld, white, M.pose(t=(0, 0, 0.053)), rings=3)
    return SimObject(
        name="jar", description="a pill jar", parts=["body", "seal", "lid"],
        synonyms={"body": ["container", "bottle"], "seal": ["tamper band", "safety ring", "band"],
                  "lid": ["cap", "top", "cover"]},
        tasks=[{"task": "break the seal", "part": "seal"}, {"task": "open it", "part": "lid"}],
        mesh=M.merge([body, seal, lid]), materials=mats.items, grasp_width=0.044, klass="thin")


def _build_radio() -> SimObject:
    mats = _Mats()
    green = mats.add(Material((0.20, 0.34, 0.26), (0.26, 0.40, 0.30), "speckle", 150.0, specular=0.2))
    chrome = mats.add(Material((0.80, 0.81, 0.83), (0.66, 0.67, 0.70), "noise", 300.0, specular=0.9, shininess=80))
    Bd, An = PART_LABEL_BASE + 0, PART_LABEL_BASE + 1
    body = M.box((0.03, 0.08, 0.055), Bd, green, M.pose(t=(0, 0, 0.0025)), subdiv=3)
    antenna = M.tube(np.array([0.0, 0.03, 0.03]), np.array([0.0, 0.045, 0.12]), 0.00035, 8, An, chrome)  # 0.7 mm
    return SimObject(
        name="radio", description="a pocket radio", parts=["body", "antenna"],
        synonyms={"body": ["case", "housing"], "antenna": ["aerial", "rod antenna"]},
        tasks=[{"task": "improve the reception", "part": "antenna"}, {"task": "put it on the shelf", "part": "body"}],
        mesh=M.merge([body, antenna]), materials=mats.items, grasp_width=0.03, klass="tiny")


def _build_probe() -> SimObject:
    mats = _Mats()
    red = mats.add(Material((0.75, 0.10, 0.10), (0.60, 0.08, 0.08), "stripes", 250.0, (0, 0, 1), specular=0.3))
    steel = mats.add(Material((0.70, 0.71, 0.73), (0.58, 0.59, 0.62), "noise", 300.0, specular=0.8, shininess=70))
    Hn, Tp = PART_LABEL_BASE + 0, PART_LABEL_BASE + 1
    handle = M.cylinder(0.005, 0.10, 16, Hn, red, M.pose(t=(0, 0, -0.03)), rings=5)
    guard = M.cylinder(0.008, 0.004, 20, Hn, red, M.pose(t=(0, 0, 0.07)))
    tip = M.cylinder(0.00075, 0.03, 8, Tp, steel, M.pose(t=(0, 0, 0.074)), rings=3)  # a 1.5 mm needle
    return SimObject(
        name="probe", description="a multimeter test probe", parts=["handle", "tip"],
        synonyms={"handle": ["grip", "insulated handle"], "tip": ["needle", "probe tip", "point"]},
        tasks=[{"task": "measure the voltage", "part": "tip"}, {"task": "put it in the drawer", "part": "handle"}],
        mesh=M.merge([handle, guard, tip]), materials=mats.items, grasp_width=0.01, klass="tiny")


BUILDERS: dict[str, Callable[[], SimObject]] = {
    "sunflowers": _build_sunflowers,
    "mug": _build_mug,
    "hammer": _build_hammer,
    "knife": _build_knife,
    "screwdriver": _build_screwdriver,
    "spray_bottle": _build_spray_bottle,
    "padlock": _build_padlock,
    "flashlight": _build_flashlight,
    "pen": _build_pen,
    "jar": _build_jar,
    "radio": _build_radio,
    "probe": _build_probe,
}
OBJECT_NAMES = tuple(BUILDERS)

_CACHE: dict[str, SimObject] = {}


def build_object(name: str) -> SimObject:
    """The named object (built once per process; treat it as read-only)."""
    from gautoao_core.errors import ConfigError

    if name not in BUILDERS:
        raise ConfigError(f"unknown simulated object '{name}'; choose one of: {', '.join(OBJECT_NAMES)}")
    if name not in _CACHE:
        _CACHE[name] = BUILDERS[name]()
    return _CACHE[name]
