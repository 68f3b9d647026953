"""The simulated static RGB-D camera (plugin ``camera: sim``): a D435i-like sensor in a sim world.

Each ``read()`` advances the world's simulated clock by one frame period, renders the scene with
the end-effector at the arm's *true* pose (see :mod:`.scene`), and applies a RealSense-like sensor
model, every effect scaled by ``noise_strength`` (0 = ideal sensor):

* depth noise with standard deviation ``depth_noise_at_1m * z**2`` (stereo error grows with z^2);
* no depth outside ``[depth_min, depth_max]`` (always, also at strength 0);
* holes at grazing angles (incidence beyond ``grazing_deg``), on dark surfaces (albedo
  luminance below ``dark_albedo``), on specular highlights, along depth edges, and a sprinkle of
  random missing pixels;
* Gaussian RGB noise of ``rgb_noise`` grey levels.

The frame carries ground-truth ``labels`` (0 background, 1 gripper, 10 + k part k); ``labels_info()``
gives the matching ``labels.json`` content; ``T_W_C()`` the camera's configured pose.
Randomness is drawn from ``(seed, frame number)``, so the same seed gives the same frames.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field, field_validator

from gautoao_core.errors import ConfigError
from gautoao_core.geometry import make_T
from gautoao_core.interfaces import Camera
from gautoao_core.registry import PluginOptions
from gautoao_core.types import Frame, Intrinsics

from .kinematics import DHChain
from .objects import OBJECT_NAMES
from .scene import TCP_OFFSET, home_joints

#: D435i colour stream at 640x480: fx = fy ~ 615 px.
D435I_FX_640 = 615.0


class SimCameraOptions(PluginOptions):
    world: str = Field("default", description="Name of the sim world shared with the sim arm (same name = same world).")
    object: str = Field("sunflowers", description=f"Object held by the gripper: one of {', '.join(OBJECT_NAMES)}.")
    width: int = Field(640, ge=16, le=4096, description="Image width, pixels (D435i colour: 640).")
    height: int = Field(480, ge=16, le=4096, description="Image height, pixels (D435i colour: 480).")
    fx: float | None = Field(None, gt=0, description="Focal length x, pixels; null = 615 * width / 640 (a D435i).")
    fy: float | None = Field(None, gt=0, description="Focal length y, pixels; null = fx.")
    cx: float | None = Field(None, description="Principal point x, pixels; null = (width - 1) / 2.")
    cy: float | None = Field(None, description="Principal point y, pixels; null = (height - 1) / 2.")
    T_W_C: list[list[float]] | None = Field(None, description=(
        "Camera pose in the world (4x4, OpenCV axes, metres); null = placed by position/look_at/distance."))
    position: list[float] | None = Field(None, description=(
        "Camera centre in W, metres; null = `distance` in front of the held object (along -y), `elevation_deg` up."))
    look_at: list[float] | None = Field(None, description="Point the camera looks at, W metres; null = the held object's centre at the home pose.")
    distance: float | None = Field(None, gt=0.05, description="Camera distance from look_at, metres; null = fit the object in view.")
    elevation_deg: float = Field(15.0, ge=-80, le=80, description="Camera elevation above the object's horizontal plane, degrees.")
    grasp_offset_mm: list[float] = Field([0.0, 0.0, 0.0], description="Grasp pose p: object shift in E (x, y, z), millimetres.")
    grasp_rpy_deg: list[float] = Field([0.0, 0.0, 0.0], description="Grasp pose p: object rotation in E (roll, pitch, yaw), degrees.")
    clutter: bool = Field(True, description="Put clutter objects (a vase, boxes, books, a cup) on the table.")
    seed: int = Field(0, description="Seed of the sensor noise (frame k uses (seed, k)).")
    noise_strength: float = Field(1.0, ge=0.0, description="Multiplier of every sensor effect below (0 = ideal sensor, range limits stay).")
    depth_noise_at_1m: float = Field(0.004, ge=0, description="Depth noise std at 1 m, metres; std = this * z^2 (1 mm at 0.5 m).")
    depth_min: float = Field(0.2, ge=0, description="Nearest valid depth, metres (D435i: ~0.2).")
    depth_max: float = Field(3.0, gt=0, description="Farthest valid depth, metres.")
    grazing_deg: float = Field(78.0, ge=0, le=90, description="Incidence angle beyond which depth goes missing (ramp of +-5 deg).")
    dark_albedo: float = Field(0.09, ge=0, le=1, description="Surfaces darker than this albedo luminance lose depth ...")
    dark_dropout: float = Field(0.5, ge=0, le=1, description="... with this probability per pixel.")
    specular_threshold: float = Field(0.3, ge=0, description="Specular highlights brighter than this lose depth ...")
    specular_dropout: float = Field(0.8, ge=0, le=1, description="... with this probability per pixel.")
    edge_jump_m: float = Field(0.03, gt=0, description="A depth step larger than this between neighbours is an edge ...")
    edge_dropout: float = Field(0.5, ge=0, le=1, description="... whose pixels lose depth with this probability.")
    speckle_dropout: float = Field(0.002, ge=0, le=1, description="Probability that any pixel loses depth at random.")
    rgb_noise: float = Field(2.0, ge=0, description="Std of Gaussian RGB noise, grey levels (0-255).")
    pixel_filter_px: float = Field(0.5, ge=0, description=(
        "Std of the pixel's footprint filter, pixels: textures are averaged over it (a pixel integrates light "
        "over its area and the lens blurs), so detail finer than the pixels fades instead of aliasing into "
        "noise that differs from view to view. An optical effect, not a sensor error: noise_strength leaves it "
        "alone. 0 = point-sampled textures."))
    supersample: int = Field(3, ge=1, le=7, description=(
        "Rays per pixel along each axis (odd) at label and depth edges: such a pixel's colour is the mean of "
        "supersample^2 rays over its area, so pixels along an edge mix the two surfaces, as a camera's do; depth "
        "and labels come from the centre ray. Other pixels keep one ray. 1 = one ray everywhere (aliased edges)."))

    @field_validator("supersample")
    @classmethod
    def _odd(cls, v: int) -> int:
        if v % 2 == 0:
            raise ValueError("must be odd (1, 3, 5, 7): the centre ray gives depth and labels")
        return v
    fps: float = Field(30.0, gt=0, description="Frame rate: the simulated clock advances 1/fps per read.")
    clock_offset_s: float = Field(1000.0, description="Offset of the camera clock from the world clock, seconds.")
    serial: str = Field("SIM-D435I-0001", description="Reported serial number.")

    @field_validator("object")
    @classmethod
    def _known(cls, v: str) -> str:
        if v not in OBJECT_NAMES:
            raise ValueError(f"unknown simulated object '{v}'; choose one of: {', '.join(OBJECT_NAMES)}")
        return v

    @field_validator("grasp_offset_mm", "grasp_rpy_deg")
    @classmethod
    def _three(cls, v: list[float]) -> list[float]:
        if len(v) != 3:
            raise ValueError("expected three numbers")
        return v


def look_at_pose(position: np.ndarray, target: np.ndarray, up: np.ndarray = np.array([0.0, 0.0, 1.0])) -> np.ndarray:
    """T_W_C of a camera at ``position`` looking at ``target`` (OpenCV axes: z forward, y down)."""
    z = np.asarray(target, float) - np.asarray(position, float)
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return make_T(np.stack([x, y, z], axis=1), position)


class SimCamera(Camera):
    """Simulated D435i-like camera rendering a sim world (a simulation, not a device)."""

    def __init__(self, options: SimCameraOptions) -> None:
        from . import mesh as M
        from .objects import build_object
        from .scene import Scene, get_world  # noqa: I001

        self.options = o = options
        self.world = get_world(o.world)
        obj = build_object(o.object)
        T_grasp = M.pose(M.rpy(*np.radians(o.grasp_rpy_deg)), np.asarray(o.grasp_offset_mm) / 1000.0)
        self.scene = Scene.build(obj, T_grasp, clutter=o.clutter)
        self.world.scene = self.scene  # the arm reports this scene's gripper as its tool model
        fx = o.fx if o.fx is not None else D435I_FX_640 * o.width / 640.0
        fy = o.fy if o.fy is not None else fx
        self._intr = Intrinsics(o.width, o.height, float(fx), float(fy),
                                float(o.cx if o.cx is not None else (o.width - 1) / 2),
                                float(o.cy if o.cy is not None else (o.height - 1) / 2))
        self._T_W_C = self._pose()
        self._renderer: Any = None
        self._cache: tuple[bytes, Any] | None = None
        self._reads = 0
        self.last_render: Any = None  # the noise-free render of the last read (tests, debugging)

    def _pose(self) -> np.ndarray:
        o = self.options
        if o.T_W_C is not None:
            from gautoao_core.geometry import rigidity_error

            T = np.asarray(o.T_W_C, np.float64)
            if T.shape != (4, 4) or rigidity_error(T) > 1e-6:
                raise ConfigError("camera.T_W_C: must be a rigid 4x4 transform (rows of 4 numbers)")
            return T
        # The default home pose with nominal kinematics: the camera pose never depends on which
        # device was created first or on the arm's (seeded) calibration errors.
        T_W_E0 = DHChain(tcp_offset=TCP_OFFSET).fk(home_joints())
        centre = T_W_E0[:3, :3] @ self.scene.object_centre_E() + T_W_E0[:3, 3]
        target = np.asarray(o.look_at, float) if o.look_at is not None else centre
        if o.position is not None:
            pos = np.asarray(o.position, float)
        else:
            half_fov = np.arctan2(min(self._intr.width, self._intr.height) / 2, self._intr.fx)
            dist = o.distance if o.distance is not None else max(0.3, 1.15 * self.scene.object_radius() / np.tan(half_fov))
            el = np.radians(o.elevation_deg)
            pos = target + dist * np.array([0.0, -np.cos(el), np.sin(el)])
        if pos.shape != (3,) or target.shape != (3,):
            raise ConfigError("camera.position and camera.look_at: three numbers each (metres)")
        return look_at_pose(pos, target)

    # ------------------------------------------------------------------ Camera API
    def _connect(self) -> None:
        from .render import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self.scene, self._intr, self._T_W_C, self.options.pixel_filter_px,
                                      self.options.supersample)

    def _disconnect(self) -> None:
        pass

    def intrinsics(self) -> Intrinsics:
        self.require_connected()
        return self._intr

    def T_W_C(self) -> np.ndarray:
        return self._T_W_C.copy()

    def labels_info(self) -> dict[str, Any]:
        return self.scene.obj.labels_info()

    def serial(self) -> str:
        return self.options.serial

    def render_clean(self, T_W_E: np.ndarray):  # noqa: ANN201
        """The noise-free :class:`~.render.Render` with the end-effector at ``T_W_E`` (requires connect)."""
        self.require_connected()
        key = np.asarray(T_W_E, np.float64).tobytes()
        if self._cache is None or self._cache[0] != key:
            self._cache = (key, self._renderer.render(T_W_E))
        return self._cache[1]

    def read(self, timeout_s: float = 5.0) -> Frame:
        self.require_connected()
        o = self.options
        self.world.advance(1.0 / o.fps)
        T_W_E = self.world.true_T_W_E()
        r = self.render_clean(T_W_E)
        self.last_render = r
        rng = np.random.default_rng([o.seed, self._reads])
        rgb, depth = apply_sensor(r, rng, o)
        frame = Frame(rgb=rgb, depth=depth, K=self._intr.K, timestamp=self.world.clock + o.clock_offset_s,
                      serial=o.serial, labels=r.labels.copy(),
                      meta={"sim_frame": self._reads, "T_W_E_true": T_W_E.tolist()})
        self._reads += 1
        return frame.validate()


_BANK: dict[int, np.ndarray] = {}


def _gaussian(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Standard normal float32 noise of ``shape``: a window at a random offset into a fixed bank.

    Drawing 0.9 M fresh normals per 640x480 RGB frame costs more than the rest of the sensor
    model; a window of a 2x larger fixed bank, at an offset and sign drawn from ``rng``, is as
    good for image noise and keeps frames deterministic per seed.
    """
    n = int(np.prod(shape))
    size = 1 << max(16, int(np.ceil(np.log2(2 * n))))
    if size not in _BANK:
        _BANK[size] = np.random.default_rng(12345).standard_normal(size, dtype=np.float32)
    bank = _BANK[size]
    start = int(rng.integers(0, size - n + 1))
    out = bank[start:start + n].reshape(shape)
    return -out if rng.random() < 0.5 else out.copy()


def apply_sensor(r: Any, rng: np.random.Generator, o: SimCameraOptions) -> tuple[np.ndarray, np.ndarray]:
    """RGB uint8 (H, W, 3) and depth float32 (H, W) (0 = no reading) from a clean render."""
    s = o.noise_strength
    H, W = r.depth.shape
    rgb = r.rgb * np.float32(255.0)
    if s > 0 and o.rgb_noise > 0:
        rgb += _gaussian(rng, rgb.shape) * np.float32(o.rgb_noise * s)
    rgb8 = np.clip(rgb + np.float32(0.5), 0, 255).astype(np.uint8)
    hit = np.isfinite(r.depth)
    z = np.where(hit, r.depth, np.float32(0.0))
    keep = hit.reshape(-1).copy()
    if s > 0:
        z = z + _gaussian(rng, z.shape) * np.float32(o.depth_noise_at_1m * s) * z * z

        def drop(candidates: np.ndarray, prob: np.ndarray | float) -> None:
            # Random draws only at the candidate pixels: the sensor model stays cheap at 640x480.
            idx = np.flatnonzero(candidates)
            p = np.clip(np.asarray(prob, np.float32) * s, 0.0, 1.0)
            keep[idx[rng.random(idx.size, dtype=np.float32) < p]] = False

        # Grazing: drop probability ramps from 0 to 1 over grazing_deg -/+ 5 deg.
        cos_lo = np.float32(np.cos(np.radians(min(90.0, o.grazing_deg - 5.0))))
        graze = (r.cos_incidence < cos_lo).reshape(-1)
        ang = np.degrees(np.arccos(np.clip(r.cos_incidence.reshape(-1)[graze], 0.0, 1.0)))
        drop(graze, (ang - (o.grazing_deg - 5.0)) / 10.0)
        drop((r.albedo_lum < o.dark_albedo).reshape(-1), o.dark_dropout)
        drop((r.highlight > o.specular_threshold).reshape(-1), o.specular_dropout)
        zc = np.where(hit, r.depth, np.float32(0.0))
        jump = np.zeros((H, W), bool)
        dx = np.abs(np.diff(zc, axis=1)) > o.edge_jump_m
        dy = np.abs(np.diff(zc, axis=0)) > o.edge_jump_m
        jump[:, 1:] |= dx
        jump[:, :-1] |= dx
        jump[1:, :] |= dy
        jump[:-1, :] |= dy
        drop(jump.reshape(-1), o.edge_dropout)
        n_speckle = rng.binomial(H * W, min(1.0, o.speckle_dropout * s))
        keep[rng.integers(0, H * W, n_speckle)] = False
    keep = keep.reshape(H, W)
    keep &= (z >= o.depth_min) & (z <= o.depth_max)
    return rgb8, np.where(keep, z, np.float32(0.0)).astype(np.float32)
