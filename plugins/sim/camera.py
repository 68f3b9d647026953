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

The frame carries ground-truth ``labels`` (0 background, 1 gripper, 10 + k part k); ``ground_truth()``
names them (the capture's ``labels.json``); ``T_W_C()`` the camera's configured pose.
Randomness is drawn from ``(seed, frame number)``, so the same seed gives the same frames.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gautoao_core.errors import ConfigError
from gautoao_core.geometry import make_T
from gautoao_core.interfaces import Camera
from gautoao_core.truth import GroundTruthInfo
from gautoao_core.types import Frame, Intrinsics

from . import SimCameraOptions
from .kinematics import DHChain
from .scene import TCP_OFFSET, home_joints

#: D435i colour stream at 640x480: fx = fy ~ 615 px.
D435I_FX_640 = 615.0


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

    def ground_truth(self) -> GroundTruthInfo:
        return GroundTruthInfo.from_json(self.scene.obj.labels_info())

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
