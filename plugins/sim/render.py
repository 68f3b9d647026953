"""Headless CPU ray casting of a :class:`~.scene.Scene` with open3d's ``RaycastingScene``.

One ray per pixel through the pixel's integer coordinates, direction
``R @ ((u - cx) / fx, (v - cy) / fy, 1)``; depth and labels are that ray's. With ``supersample``
s > 1, pixels at a label or depth edge (where the pixel's area may straddle two surfaces) get
s x s - 1 more rays spread over their area and take the mean colour (adaptive supersampling: the
cost grows with the edge pixels, not with s^2 x the image). With the un-normalised direction the hit parameter
``t_hit`` is exactly the camera z-depth (open3d measures ``t`` in units of the direction's length;
a rigid change of frame keeps it), the same convention as
:func:`gautoao_core.geometry.backproject`. Distortion is not modelled (the camera reports zeros).

Two scenes are kept: the background in W, cast once per camera and cached (the camera is
static), and object + gripper in E, cast every frame with the rays moved into E by
``T_E_C = inv(T_W_E) @ T_W_C`` and only inside the image box the E-frame bounds project to.
A pixel shows whichever surface is nearer.

Shading: smooth normals (vertex normals interpolated across each triangle, face normals across
creases), procedural solid textures evaluated at the hit point in the surface's own frame (O for
the object, E for the gripper, W for the background) so texture sticks to the surface, averaged
over the pixel's footprint (``pixel_filter_px``, see :meth:`MaterialTable.albedo`); Lambertian
diffuse light from a fixed direction in W plus ambient light, and a Blinn-Phong highlight on
specular materials. The sensor model (noise, missing depth) is applied by the camera on top.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gautoao_core.geometry import invert
from gautoao_core.truth import is_part
from gautoao_core.types import Intrinsics

from .mesh import PATTERNS, Material, Mesh
from .scene import Scene

AMBIENT = 0.38
DIFFUSE = 0.72

# Fixed wave vectors of the solid noise: a sum of six sinusoids in random directions, two per octave.
_rng = np.random.default_rng(20240611)
_WAVES = _rng.normal(size=(6, 3))
_WAVES /= np.linalg.norm(_WAVES, axis=1, keepdims=True)
_WAVES *= np.array([1.0, 1.0, 2.13, 2.13, 4.37, 4.37])[:, None]
_PHASES = _rng.uniform(0, 2 * np.pi, 6)
_AMPS = np.array([1.0, 1.0, 0.5, 0.5, 0.25, 0.25])
_WAVES_2PI = (_WAVES.T * 2 * np.pi).astype(np.float32)
_PHASES32 = _PHASES.astype(np.float32)
_AMPS32 = (_AMPS / 2.0).astype(np.float32)
del _rng


def lin(a: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``a @ M`` for (N, 3) x (3, k): einsum, because BLAS gemm is slow for tiny inner sizes (and threads)."""
    return np.einsum("ij,jk->ik", a, M.astype(a.dtype, copy=False))


#: Squared frequency (cycles per unit) of each sinusoid of the solid noise.
_FREQ2 = (np.linalg.norm(_WAVES, axis=1) ** 2).astype(np.float32)


def filter_gain(freq2: np.ndarray | float, sigma: np.ndarray | None) -> np.ndarray | float:
    """Gain of a Gaussian filter of std ``sigma`` on a sinusoid of squared frequency ``freq2``
    (same length unit): exp(-2 pi^2 sigma^2 f^2). ``sigma`` None = point sampling (gain 1)."""
    if sigma is None:
        return 1.0
    return np.exp(np.float32(-2 * np.pi ** 2) * np.square(sigma) * freq2)


def solid_noise(p: np.ndarray, sigma: np.ndarray | None = None) -> np.ndarray:
    """Smooth band-limited noise in about [-1, 1] at points ``p`` (N, 3) (unit = one cycle).

    ``sigma`` (N,): std of the pixel's footprint in the same unit; each sinusoid is attenuated by
    the Gaussian filter's gain at its frequency, which is the exact average of a sinusoid over a
    Gaussian footprint (the footprint is taken as isotropic)."""
    ph = lin(p.astype(np.float32), _WAVES_2PI) + _PHASES32
    np.sin(ph, out=ph)
    if sigma is None:
        return ph @ _AMPS32
    return np.einsum("ij,ij->i", ph, filter_gain(_FREQ2[None], sigma[:, None]) * _AMPS32[None])


@dataclass
class MaterialTable:
    """Materials as arrays (for vectorised shading)."""

    c1: np.ndarray      # (M, 3)
    c2: np.ndarray      # (M, 3)
    pattern: np.ndarray  # (M,) index into PATTERNS
    scale: np.ndarray   # (M,)
    axis: np.ndarray    # (M, 3) unit
    specular: np.ndarray  # (M,)
    shininess: np.ndarray  # (M,)

    @classmethod
    def from_materials(cls, mats: list[Material]) -> MaterialTable:
        c1 = np.array([m.colour for m in mats], np.float32)
        c2 = np.array([m.colour2 if m.colour2 is not None else tuple(0.7 * np.array(m.colour)) for m in mats], np.float32)
        ax = np.array([m.axis for m in mats], np.float32)
        ax /= np.linalg.norm(ax, axis=1, keepdims=True)
        f32 = np.float32
        return cls(c1, c2, np.array([PATTERNS.index(m.pattern) for m in mats]), np.array([m.scale for m in mats], f32),
                   ax, np.array([m.specular for m in mats], f32), np.array([m.shininess for m in mats], f32))

    def albedo(self, mat: np.ndarray, p: np.ndarray, footprint: np.ndarray | None = None) -> np.ndarray:
        """RGB albedo (N, 3) in [0, 1] of materials ``mat`` (N,) at local points ``p`` (N, 3) metres,
        averaged over a Gaussian pixel footprint of std ``footprint`` (N,) metres (None = point samples).

        The average is taken per sinusoid (pattern contrast falls with its frequency), so a
        texture finer than the pixels fades to its mean colour instead of aliasing into noise
        that differs from view to view, as a camera's pixel area and lens blur make it do."""
        sc = self.scale[mat][:, None]
        ps = p * sc
        s = None if footprint is None else np.asarray(footprint, np.float32) * sc[:, 0]
        n = solid_noise(ps, s)
        pat = self.pattern[mat]
        ax = self.axis[mat]
        along = np.einsum("ij,ij->i", p, ax)
        mix = np.full(len(mat), 0.5, np.float32)
        sel = pat == PATTERNS.index("noise")
        mix[sel] = 0.5 + 0.6 * n[sel]
        sel = pat == PATTERNS.index("stripes")
        mix[sel] = 0.5 + 0.5 * np.sin(2 * np.pi * along[sel] * sc[sel, 0] + 1.5 * n[sel]) * (
            1.0 if s is None else filter_gain(1.0, s[sel]))
        sel = pat == PATTERNS.index("speckle")
        mix[sel] = 0.5 + 1.3 * n[sel]
        sel = pat == PATTERNS.index("grain")
        if sel.any():
            radial = np.linalg.norm(p[sel] - along[sel, None] * ax[sel], axis=1)
            mix[sel] = 0.5 + 0.5 * np.sin(2 * np.pi * radial * sc[sel, 0] * 3 + 2.5 * n[sel]) * (
                1.0 if s is None else filter_gain(9.0, s[sel]))
        mix = np.clip(mix, 0.0, 1.0)[:, None]
        return self.c1[mat] * (1 - mix) + self.c2[mat] * mix


@dataclass
class Render:
    """A noise-free render (H x W).

    depth: float32 z-depth metres (inf = nothing hit); labels: uint8 ids; rgb: float32 (H, W, 3)
    shaded colour in [0, 1]; cos_incidence: float32 |cos| of the angle between ray and normal;
    albedo_lum: float32 albedo luminance; highlight: float32 specular term; T_E_C: the camera pose
    in E the object was rendered with (4x4).
    """

    depth: np.ndarray
    labels: np.ndarray
    rgb: np.ndarray
    cos_incidence: np.ndarray
    albedo_lum: np.ndarray
    highlight: np.ndarray
    T_E_C: np.ndarray
    T_W_E: np.ndarray


def corner_normals(m: Mesh, crease_deg: float = 35.0) -> np.ndarray:
    """float32 (F, 3, 3): per triangle corner, the area-weighted vertex normal (smooth shading),
    or the face normal where they differ by more than ``crease_deg`` (box edges, cap rims)."""
    v = m.vertices[m.triangles]  # (F, 3, 3)
    fn = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])  # length = 2 * area
    vn = np.zeros_like(m.vertices)
    for k in range(3):
        np.add.at(vn, m.triangles[:, k], fn)
    vn /= np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-20)
    fn_u = fn / np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-20)
    cn = vn[m.triangles]  # (F, 3, 3)
    sharp = np.einsum("fkc,fc->fk", cn, fn_u) < np.cos(np.radians(crease_deg))
    cn[sharp] = np.repeat(fn_u[:, None, :], 3, axis=1)[sharp]
    return cn.astype(np.float32)


def _tensor_mesh(m: Mesh):  # noqa: ANN202 (open3d type)
    import open3d as o3d

    tm = o3d.t.geometry.TriangleMesh()
    tm.vertex.positions = o3d.core.Tensor(m.vertices.astype(np.float32))
    tm.triangle.indices = o3d.core.Tensor(m.triangles.astype(np.int32))
    return tm


class Renderer:
    """Ray-casts a scene for a static pinhole camera at ``T_W_C`` (OpenCV axes)."""

    def __init__(self, scene: Scene, intr: Intrinsics, T_W_C: np.ndarray, pixel_filter_px: float = 0.0,
                 supersample: int = 1) -> None:
        import open3d as o3d

        #: rays per pixel along each axis at edges: an edge pixel's colour is the mean of s x s rays
        #: spread over its area (it blends the surfaces it straddles); depth and labels come from the
        #: centre ray, the pixel's own. Only edge pixels get the extra rays (adaptive supersampling).
        self.supersample = s = int(supersample)
        if s < 1 or s % 2 == 0:
            raise ValueError(f"supersample must be an odd number >= 1 (got {s}): the centre ray gives depth and labels")
        c = s // 2
        #: (s*s - 1, 2) subpixel offsets (du, dv) of the extra rays, the centre left out
        self._offsets = np.array([((j - c) / s, (i - c) / s) for i in range(s) for j in range(s) if (i, j) != (c, c)],
                                 np.float64).reshape(-1, 2)
        #: std of the texture filter in pixels (0 = point-sampled texture), see MaterialTable.albedo
        self.pixel_filter_px = float(pixel_filter_px)
        self.scene = scene
        self.intr = intr
        self.T_W_C = np.asarray(T_W_C, np.float64)
        self.mats = MaterialTable.from_materials(scene.materials)
        self._o3d = o3d
        self._rs_static = o3d.t.geometry.RaycastingScene()
        self._rs_static.add_triangles(_tensor_mesh(scene.static))
        self._rs_dynamic = o3d.t.geometry.RaycastingScene()
        self._rs_dynamic.add_triangles(_tensor_mesh(scene.dynamic))
        self._T_O_E = invert(scene.T_E_O)
        self._cn_static = corner_normals(scene.static)
        self._cn_dynamic = corner_normals(scene.dynamic)
        u, v = np.meshgrid(np.arange(intr.width, dtype=np.float64), np.arange(intr.height, dtype=np.float64))
        self.dirs_C = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], -1).astype(np.float32)
        used = scene.dynamic.vertices[np.unique(scene.dynamic.triangles)]
        lo, hi = used.min(0), used.max(0)
        self._corners_E = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        self._bg: dict[str, np.ndarray] | None = None

    # ------------------------------------------------------------------ casting
    def _cast(self, rs, T_S_C: np.ndarray, dirs_C: np.ndarray) -> dict[str, np.ndarray]:  # noqa: ANN001
        """Cast rays of camera-frame directions ``dirs_C`` (N, 3) into scene ``rs``, whose frame S sees
        the camera at ``T_S_C``."""
        d = lin(np.ascontiguousarray(dirs_C, np.float32), T_S_C[:3, :3].T)
        rays = np.empty((len(d), 6), np.float32)
        rays[:, :3] = T_S_C[:3, 3]
        rays[:, 3:] = d
        ans = rs.cast_rays(self._o3d.core.Tensor(rays))
        t = ans["t_hit"].numpy()
        prim = ans["primitive_ids"].numpy()
        hit = np.isfinite(t)
        cn = self._cn_static if rs is self._rs_static else self._cn_dynamic
        nrm = np.zeros((len(t), 3), np.float32)
        if hit.any():  # smooth normal: corner normals interpolated with the hit's barycentric uv
            uv = ans["primitive_uvs"].numpy()[hit]
            c = cn[prim[hit]]
            n = (1 - uv[:, :1] - uv[:, 1:]) * c[:, 0] + uv[:, :1] * c[:, 1] + uv[:, 1:] * c[:, 2]
            nrm[hit] = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        return {"t": t, "prim": prim, "normal": nrm, "hit": hit, "dir": d}

    def _box(self, T_E_C: np.ndarray) -> tuple[int, int, int, int]:
        pc = (self._corners_E - T_E_C[:3, 3]) @ T_E_C[:3, :3]  # E corners in camera coordinates
        W, H = self.intr.width, self.intr.height
        if np.any(pc[:, 2] < 0.02):
            return (0, H, 0, W)
        uv = pc[:, :2] / pc[:, 2:3] * [self.intr.fx, self.intr.fy] + [self.intr.cx, self.intr.cy]
        u0, v0 = np.floor(uv.min(0)).astype(int) - 1
        u1, v1 = np.ceil(uv.max(0)).astype(int) + 2
        return (int(np.clip(v0, 0, H)), int(np.clip(v1, 0, H)), int(np.clip(u0, 0, W)), int(np.clip(u1, 0, W)))

    def _subpixel_dirs(self, vv: np.ndarray, uu: np.ndarray) -> np.ndarray:
        """(P * (s*s - 1), 3) camera-frame directions of the extra rays of pixels (vv, uu), pixel-major."""
        o = self._offsets
        u = (uu[:, None] + o[None, :, 0]).ravel()
        v = (vv[:, None] + o[None, :, 1]).ravel()
        i = self.intr
        return np.stack([(u - i.cx) / i.fx, (v - i.cy) / i.fy, np.ones_like(u)], -1).astype(np.float32)

    # ------------------------------------------------------------------ rendering
    def _shade(self, mat: np.ndarray, p_local: np.ndarray, n: np.ndarray, view: np.ndarray,
               z: np.ndarray) -> tuple[np.ndarray, ...]:
        """Shading of N surface points: (rgb (N,3), cos_incidence, albedo luminance, highlight).

        mat: (N,) material ids; p_local: (N, 3) texture points; n: (N, 3) normals in W (any sign);
        view: (N, 3) unit directions towards the camera in W; z: (N,) camera z-depth, metres.
        """
        # the interpolated normals from _cast are unit vectors already
        cosv = np.einsum("ij,ij->i", n, view)
        n = np.where((cosv < 0)[:, None], -n, n)  # two-sided surfaces: normal faces the camera
        footprint = None
        if self.pixel_filter_px > 0:
            # A pixel covers z / f metres facing the camera and 1 / cos as much along the slant;
            # the isotropic stand-in keeps the footprint's area (geometric mean of the two axes).
            f = np.float32(np.sqrt(self.intr.fx * self.intr.fy))
            footprint = self.pixel_filter_px * z / f / np.sqrt(np.maximum(np.abs(cosv), 0.1))
        alb = self.mats.albedo(mat, p_local, footprint)
        L = self.scene.light_dir_W.astype(np.float32)
        ndl = np.clip(n @ L, 0.0, None)
        half = view + L
        half /= np.linalg.norm(half, axis=1, keepdims=True)
        ndh = np.clip(np.einsum("ij,ij->i", n, half), 0.0, 1.0)
        spec = self.mats.specular[mat] * ndh ** self.mats.shininess[mat] * (ndl > 0)
        rgb = alb * (AMBIENT + DIFFUSE * ndl)[:, None] + spec[:, None]
        return rgb, np.abs(cosv), alb @ np.array([0.299, 0.587, 0.114], np.float32), spec

    def _shade_static(self, cast: dict[str, np.ndarray], sel: np.ndarray) -> tuple[np.ndarray, ...]:
        """Shading of the static-scene hits ``sel`` (bool) of a cast from the camera."""
        d = cast["dir"][sel]
        p_W = self.T_W_C[:3, 3].astype(np.float32) + d * cast["t"][sel, None]
        view = -d / np.linalg.norm(d, axis=1, keepdims=True)
        return self._shade(self.scene.static.material[cast["prim"][sel]], p_W, cast["normal"][sel], view, cast["t"][sel])

    def _shade_dynamic(self, cast: dict[str, np.ndarray], sel: np.ndarray, T_E_C: np.ndarray,
                       T_W_E: np.ndarray) -> tuple[np.ndarray, ...]:
        """Shading of the object/gripper hits ``sel`` (bool) of a cast in E: (rgb, cos, lum, spec, labels)."""
        mesh = self.scene.dynamic
        prim = cast["prim"][sel]
        lab = mesh.label[prim]
        d_E = cast["dir"][sel]
        t = cast["t"][sel]
        p_E = T_E_C[:3, 3].astype(np.float32) + d_E * t[:, None]
        p_O = lin(p_E, self._T_O_E[:3, :3].T) + self._T_O_E[:3, 3].astype(np.float32)
        p_local = np.where(is_part(lab)[:, None], p_O, p_E)  # object texture sticks to O
        R = T_W_E[:3, :3].astype(np.float32)
        d_W = lin(d_E, R.T)
        view = -d_W / np.linalg.norm(d_W, axis=1, keepdims=True)
        return (*self._shade(mesh.material[prim], p_local, lin(cast["normal"][sel], R.T), view, t), lab)

    def _supersampled(self, vv: np.ndarray, uu: np.ndarray, centre: np.ndarray, T_E_C: np.ndarray | None,
                      T_W_E: np.ndarray | None) -> np.ndarray:
        """(P, 3) mean colour of the s x s rays of pixels (vv, uu) whose centre ray gave ``centre``
        (unclipped); ``T_E_C`` None = the static scene alone."""
        dirs = self._subpixel_dirs(vv, uu)
        rgb = np.zeros((len(dirs), 3), np.float32)
        st = self._cast(self._rs_static, self.T_W_C, dirs)
        t_st = np.where(st["hit"], st["t"], np.inf)
        near = np.zeros(len(dirs), bool)
        if T_E_C is not None:
            dy = self._cast(self._rs_dynamic, T_E_C, dirs)
            near = dy["hit"] & (dy["t"] < t_st)
            if near.any():
                rgb[near] = self._shade_dynamic(dy, near, T_E_C, T_W_E)[0]
        far = st["hit"] & ~near
        if far.any():
            rgb[far] = self._shade_static(st, far)[0]
        k = len(self._offsets)
        return (rgb.reshape(-1, k, 3).sum(1) + centre) / (k + 1)

    @staticmethod
    def _edges(depth: np.ndarray, labels: np.ndarray) -> np.ndarray:
        """bool (H, W): pixels whose 8-neighbourhood holds another label or a depth step of more than
        1 % (nothing hit counts as far): where a pixel's area may straddle two surfaces."""
        z = np.where(np.isfinite(depth), depth, np.float32(1e6))
        H, W = labels.shape
        edge = np.zeros((H, W), bool)
        for dv, du in ((0, 1), (1, 0), (1, 1), (1, -1)):
            a = (slice(0, H - dv), slice(max(-du, 0), W - max(du, 0)))
            b = (slice(dv, H), slice(max(du, 0), W - max(-du, 0)))
            step = (labels[a] != labels[b]) | (np.abs(z[a] - z[b]) > 0.01 * np.minimum(z[a], z[b]))
            edge[a] |= step
            edge[b] |= step
        return edge

    def _render_background(self) -> dict[str, np.ndarray]:
        H, W = self.intr.height, self.intr.width
        bg = self._cast(self._rs_static, self.T_W_C, self.dirs_C.reshape(-1, 3))
        hit = bg["hit"]
        out = {"depth": np.where(hit, bg["t"], np.inf).astype(np.float32).reshape(H, W),
               "rgb": np.zeros((H * W, 3), np.float32), "cos": np.zeros(H * W, np.float32),
               "lum": np.zeros(H * W, np.float32), "spec": np.zeros(H * W, np.float32)}
        if hit.any():
            rgb, cos, lum, spec = self._shade_static(bg, hit)
            out["rgb"][hit], out["cos"][hit], out["lum"][hit], out["spec"][hit] = rgb, cos, lum, spec
        out["rgb"] = out["rgb"].reshape(H, W, 3)
        for k in ("cos", "lum", "spec"):
            out[k] = out[k].reshape(H, W)
        out["rgb_centre"] = out["rgb"].copy()  # the centre rays alone (what edges near the object start from)
        if self.supersample > 1:  # the static scene's own edges, once
            vv, uu = np.nonzero(self._edges(out["depth"], np.zeros((H, W), np.uint8)))
            if len(vv):
                out["rgb"][vv, uu] = self._supersampled(vv, uu, out["rgb"][vv, uu], None, None)
        return out

    def render(self, T_W_E: np.ndarray) -> Render:
        """Noise-free render with the end-effector (really) at ``T_W_E``."""
        T_W_E = np.asarray(T_W_E, np.float64)
        T_E_C = invert(T_W_E) @ self.T_W_C
        if self._bg is None:
            self._bg = self._render_background()  # static camera, static background: cast once
        bg = self._bg
        depth, rgb, centre = bg["depth"].copy(), bg["rgb"].copy(), bg["rgb_centre"].copy()
        cos, lum, spec = bg["cos"].copy(), bg["lum"].copy(), bg["spec"].copy()
        labels = np.zeros(depth.shape, np.uint8)
        v0, v1, u0, u1 = self._box(T_E_C)
        if v1 > v0 and u1 > u0:
            fg = self._cast(self._rs_dynamic, T_E_C, self.dirs_C[v0:v1, u0:u1].reshape(-1, 3))
            nearer = fg["hit"] & (fg["t"] < depth[v0:v1, u0:u1].ravel())
            if nearer.any():
                c, cs, lm, sp, lab = self._shade_dynamic(fg, nearer, T_E_C, T_W_E)
                vv, uu = np.divmod(np.flatnonzero(nearer), u1 - u0)
                vv += v0
                uu += u0
                depth[vv, uu] = fg["t"][nearer]
                labels[vv, uu] = lab
                rgb[vv, uu] = c
                centre[vv, uu] = c
                cos[vv, uu], lum[vv, uu], spec[vv, uu] = cs, lm, sp
            if self.supersample > 1:  # edges inside the object's box (the rest is the cached background)
                box = (slice(v0, v1), slice(u0, u1))
                vv, uu = np.nonzero(self._edges(depth[box], labels[box]))
                vv += v0
                uu += u0
                if len(vv):
                    rgb[vv, uu] = self._supersampled(vv, uu, centre[vv, uu], T_E_C, T_W_E)
        return Render(depth=depth, labels=labels, rgb=np.clip(rgb, 0, 1), cos_incidence=cos, albedo_lum=lum,
                      highlight=spec, T_E_C=T_E_C, T_W_E=T_W_E)
