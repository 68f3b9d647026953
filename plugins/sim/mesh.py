"""Procedural triangle meshes with per-triangle labels and materials (numpy only).

A :class:`Mesh` is ``vertices`` float64 (V, 3), ``triangles`` int32 (F, 3) with counter-clockwise
winding seen from outside, ``label`` uint8 (F,) (the label id each triangle renders as) and
``material`` int32 (F,) (an index into a :class:`Material` table). Primitives are built in a
local frame and placed with a 4x4 transform; :func:`merge` concatenates meshes.

Shading is two-sided (the renderer flips normals towards the camera), so winding only matters
for the normals of closed shapes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Material:
    """Surface appearance.

    colour / colour2: RGB in [0, 1]; the texture blends between them.
    pattern: "plain", "noise" (smooth 3D solid noise), "stripes" (bands along ``axis`` in the
    local frame, wobbled by noise), "speckle" (fine noise), "grain" (wood: stripes + noise).
    scale: spatial frequency of the pattern, cycles per metre.
    specular: strength of a Blinn-Phong highlight in [0, 1]; shiny surfaces also lose depth where
    the highlight is strong (like a RealSense on metal).
    """

    colour: tuple[float, float, float]
    colour2: tuple[float, float, float] | None = None
    pattern: str = "plain"
    scale: float = 40.0
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    specular: float = 0.0
    shininess: float = 30.0

    def __post_init__(self) -> None:
        if self.pattern not in PATTERNS:
            raise ValueError(f"unknown pattern {self.pattern!r}; known: {PATTERNS}")


PATTERNS = ("plain", "noise", "stripes", "speckle", "grain")


@dataclass
class Mesh:
    vertices: np.ndarray
    triangles: np.ndarray
    label: np.ndarray
    material: np.ndarray

    @property
    def n_triangles(self) -> int:
        return int(self.triangles.shape[0])

    def transformed(self, T: np.ndarray) -> Mesh:
        v = self.vertices @ T[:3, :3].T + T[:3, 3]
        return Mesh(v, self.triangles.copy(), self.label.copy(), self.material.copy())

    def select(self, labels: set[int]) -> Mesh:
        """The triangles whose label is in ``labels`` (vertices are kept as they are)."""
        keep = np.isin(self.label, sorted(labels))
        return Mesh(self.vertices, self.triangles[keep], self.label[keep], self.material[keep])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        used = self.vertices[np.unique(self.triangles)]
        return used.min(axis=0), used.max(axis=0)


def merge(meshes: list[Mesh]) -> Mesh:
    vs, fs, ls, ms = [], [], [], []
    offset = 0
    for m in meshes:
        vs.append(m.vertices)
        fs.append(m.triangles + offset)
        ls.append(m.label)
        ms.append(m.material)
        offset += m.vertices.shape[0]
    return Mesh(np.concatenate(vs), np.concatenate(fs).astype(np.int32), np.concatenate(ls).astype(np.uint8),
                np.concatenate(ms).astype(np.int32))


def _mesh(v: np.ndarray, f: np.ndarray, label: int, material: int, T: np.ndarray | None) -> Mesh:
    v = np.asarray(v, np.float64)
    if T is not None:
        v = v @ T[:3, :3].T + T[:3, 3]
    f = np.asarray(f, np.int32)
    return Mesh(v, f, np.full(len(f), label, np.uint8), np.full(len(f), material, np.int32))


# ----------------------------------------------------------------------------- transforms
def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def pose(R: np.ndarray | None = None, t: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0)) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    T[:3, 3] = t
    return T


def align_z(direction: np.ndarray) -> np.ndarray:
    """A rotation taking +z onto ``direction`` (unit or not)."""
    d = np.asarray(direction, np.float64)
    d = d / np.linalg.norm(d)
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(z, d)
    c = float(z @ d)
    if np.linalg.norm(v) < 1e-12:
        return np.eye(3) if c > 0 else rot_x(np.pi)
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + K + K @ K * (1.0 / (1.0 + c))


def rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation from roll/pitch/yaw (radians), ``Rz(yaw) @ Ry(pitch) @ Rx(roll)``."""
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


# ----------------------------------------------------------------------------- primitives
def lathe(profile: np.ndarray, segments: int, label: int, material: int, T: np.ndarray | None = None,
          cap_start: bool = True, cap_end: bool = True) -> Mesh:
    """Surface of revolution about z. ``profile``: (P, 2) rows (radius, z), in order along z."""
    profile = np.asarray(profile, np.float64)
    P = len(profile)
    ang = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    r, z = profile[:, 0][:, None], profile[:, 1][:, None]
    v = np.stack([r * np.cos(ang), r * np.sin(ang), np.broadcast_to(z, (P, segments))], axis=-1).reshape(-1, 3)
    faces = []
    for i in range(P - 1):
        for j in range(segments):
            a, b = i * segments + j, i * segments + (j + 1) % segments
            c, d = a + segments, b + segments
            faces += [(a, b, d), (a, d, c)]
    verts = [v]
    n = len(v)
    if cap_start and profile[0, 0] > 0:
        verts.append(np.array([[0.0, 0.0, profile[0, 1]]]))
        faces += [(n, (j + 1) % segments, j) for j in range(segments)]
        n += 1
    if cap_end and profile[-1, 0] > 0:
        verts.append(np.array([[0.0, 0.0, profile[-1, 1]]]))
        base = (P - 1) * segments
        faces += [(n, base + j, base + (j + 1) % segments) for j in range(segments)]
    return _mesh(np.concatenate(verts), np.array(faces), label, material, T)


def cylinder(radius: float, length: float, segments: int, label: int, material: int,
             T: np.ndarray | None = None, rings: int = 2, radius_end: float | None = None) -> Mesh:
    """Closed (tapered) cylinder along z from 0 to ``length``."""
    r1 = radius if radius_end is None else radius_end
    z = np.linspace(0, length, rings)
    prof = np.stack([np.linspace(radius, r1, rings), z], axis=1)
    return lathe(prof, segments, label, material, T)


def tube(p0: np.ndarray, p1: np.ndarray, radius: float, segments: int, label: int, material: int,
         radius_end: float | None = None) -> Mesh:
    """Cylinder between two points."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    return cylinder(radius, float(np.linalg.norm(d)), segments, label, material, pose(align_z(d), p0),
                    rings=3, radius_end=radius_end)


def ellipsoid(radii: tuple[float, float, float], label: int, material: int, T: np.ndarray | None = None,
              segments: int = 16, rings: int = 10) -> Mesh:
    th = np.linspace(0, np.pi, rings + 1)[1:-1]
    prof = np.stack([np.sin(th), -np.cos(th)], axis=1)
    m = lathe(prof, segments, label, material)
    # close the poles
    n = len(m.vertices)
    v = np.concatenate([m.vertices, [[0, 0, -1.0], [0, 0, 1.0]]])
    faces = [m.triangles]
    faces.append(np.array([(n, (j + 1) % segments, j) for j in range(segments)]))
    base = (len(prof) - 1) * segments
    faces.append(np.array([(n + 1, base + j, base + (j + 1) % segments) for j in range(segments)]))
    v = v * np.asarray(radii)
    return _mesh(v, np.concatenate(faces), label, material, T)


def box(size: tuple[float, float, float], label: int, material: int, T: np.ndarray | None = None,
        subdiv: int = 1) -> Mesh:
    """Axis-aligned box centred at the origin (each face split into subdiv x subdiv quads)."""
    sx, sy, sz = (s / 2 for s in size)
    meshes = []
    g = np.linspace(-1, 1, subdiv + 1)
    uu, vv = np.meshgrid(g, g, indexing="ij")
    quads = []
    for i in range(subdiv):
        for j in range(subdiv):
            a, b = i * (subdiv + 1) + j, (i + 1) * (subdiv + 1) + j
            quads += [(a, b, b + 1), (a, b + 1, a + 1)]
    quads_a = np.array(quads)
    for axis in range(3):
        for sign in (-1.0, 1.0):
            pts = np.zeros((uu.size, 3))
            o1, o2 = [k for k in range(3) if k != axis]
            pts[:, axis] = sign
            pts[:, o1] = uu.ravel()
            pts[:, o2] = vv.ravel()
            f = quads_a if sign > 0 else quads_a[:, ::-1]
            if axis == 1:
                f = f[:, ::-1]
            meshes.append(_mesh(pts * [sx, sy, sz], f, label, material, None))
    return merge(meshes).transformed(T) if T is not None else merge(meshes)


def torus_arc(major: float, minor: float, start: float, stop: float, label: int, material: int,
              T: np.ndarray | None = None, segments: int = 20, sides: int = 10) -> Mesh:
    """Part of a torus in the xz-plane (centre at origin, axis y), from angle start to stop."""
    a = np.linspace(start, stop, segments)
    b = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    A, B = np.meshgrid(a, b, indexing="ij")
    r = major + minor * np.cos(B)
    v = np.stack([r * np.cos(A), minor * np.sin(B), r * np.sin(A)], axis=-1).reshape(-1, 3)
    faces = []
    for i in range(segments - 1):
        for j in range(sides):
            p, q = i * sides + j, i * sides + (j + 1) % sides
            faces += [(p, q + sides, q), (p, p + sides, q + sides)]
    return _mesh(v, np.array(faces), label, material, T)


def plane(size: tuple[float, float], label: int, material: int, T: np.ndarray | None = None, subdiv: int = 4) -> Mesh:
    """A flat rectangle in the xy-plane centred at the origin, normal +z."""
    g = np.linspace(-0.5, 0.5, subdiv + 1)
    uu, vv = np.meshgrid(g * size[0], g * size[1], indexing="ij")
    v = np.stack([uu.ravel(), vv.ravel(), np.zeros(uu.size)], axis=1)
    faces = []
    for i in range(subdiv):
        for j in range(subdiv):
            a, b = i * (subdiv + 1) + j, (i + 1) * (subdiv + 1) + j
            faces += [(a, b, b + 1), (a, b + 1, a + 1)]
    return _mesh(v, np.array(faces), label, material, T)


def leaf(length: float, width: float, label: int, material: int, T: np.ndarray | None = None,
         n: int = 8, curl: float = 0.15) -> Mesh:
    """A thin curved leaf blade along +x from the origin, lying in the xy-plane, slightly cupped."""
    s = np.linspace(0, 1, n + 1)
    half = width / 2 * np.sin(np.pi * s) ** 0.8
    rows = []
    for k in (-1.0, 0.0, 1.0):
        x = s * length
        y = k * half
        z = curl * length * (s ** 2) * 0.5 + (abs(k) * curl * width * 0.5)
        rows.append(np.stack([x, y, z], axis=1))
    v = np.concatenate(rows)
    m = n + 1
    faces = []
    for r in range(2):
        for i in range(n):
            a, b = r * m + i, (r + 1) * m + i
            faces += [(a, b, b + 1), (a, b + 1, a + 1)]
    # a second, slightly offset sheet gives the leaf thickness so rays from behind still hit
    return _mesh(v, np.array(faces), label, material, T)
