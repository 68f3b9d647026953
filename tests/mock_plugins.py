"""Mock plugins of every kind, registered through the real registry like any plugin.

Small and deterministic; they exist to test the framework, not to produce meaningful output.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from gautoao_core.errors import FrameTimeoutError
from gautoao_core.hookspec import hookimpl
from gautoao_core.interfaces import Arm, Camera, FeatureExtractor, PartSelector, RasterOutput, Segmenter, Splatter
from gautoao_core.registry import ComponentSpec, PluginOptions
from gautoao_core.types import LEVELS, ArmState, Frame, ImageInput, Intrinsics, LevelMasks, MaskSet, PartAnswer


class MockCameraOptions(PluginOptions):
    width: int = Field(32, ge=8, description="Image width, px.")
    height: int = Field(24, ge=8, description="Image height, px.")
    fail_after: int | None = Field(None, description="Time out on every read after this many reads (fault injection).")


class MockCamera(Camera):
    def __init__(self, o: MockCameraOptions) -> None:
        self.o = o
        self.reads = 0

    def _connect(self) -> None: ...
    def _disconnect(self) -> None: ...

    def intrinsics(self) -> Intrinsics:
        self.require_connected()
        return Intrinsics(self.o.width, self.o.height, 30.0, 30.0, self.o.width / 2, self.o.height / 2)

    def T_W_C(self) -> np.ndarray:
        T = np.eye(4)
        T[2, 3] = -0.5
        return T

    def read(self, timeout_s: float = 5.0) -> Frame:
        self.require_connected()
        if self.o.fail_after is not None and self.reads >= self.o.fail_after:
            raise FrameTimeoutError("mock camera: no frame")
        self.reads += 1
        rgb = np.full((self.o.height, self.o.width, 3), (self.reads * 7) % 256, np.uint8)
        depth = np.full((self.o.height, self.o.width), 0.5, np.float32)
        return Frame(rgb, depth, self.intrinsics().K, timestamp=float(self.reads), serial="mock-0")


class MockArmOptions(PluginOptions):
    limit_deg: float = Field(360.0, gt=0, description="Symmetric joint limit, degrees.")


class MockArm(Arm):
    def __init__(self, o: MockArmOptions) -> None:
        self.o = o
        self.q = np.zeros(6)
        self.moves = 0

    def _connect(self) -> None: ...
    def _disconnect(self) -> None: ...

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        lim = np.radians(self.o.limit_deg)
        return np.full(6, -lim), np.full(6, lim)

    def state(self) -> ArmState:
        self.require_connected()
        c, s = np.cos(self.q[5]), np.sin(self.q[5])
        T = np.eye(4)
        T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
        return ArmState(T, self.q.copy(), float(self.moves))

    def _move_joints(self, q: np.ndarray, speed: float, acceleration: float) -> None:
        self.q = q.copy()
        self.moves += 1

    def stop(self) -> None: ...


class MockSegmenter(Segmenter):
    def segment(self, image: ImageInput, prompts=None) -> MaskSet:
        h, w = image.rgb.shape[:2]
        m = np.zeros((1, h, w), bool)
        m[0, h // 4: 3 * h // 4, w // 4: 3 * w // 4] = True
        return MaskSet({lv: LevelMasks(m.copy(), np.array([0.9], np.float32)) for lv in LEVELS})


class MockClip(FeatureExtractor):
    family = "clip"

    @property
    def dim(self) -> int:
        return 8

    def _unit(self, x: np.ndarray) -> np.ndarray:
        return (x / np.linalg.norm(x, axis=1, keepdims=True)).astype(np.float32)

    def embed_text(self, texts):
        return self._unit(np.stack([np.random.default_rng(abs(hash(t)) % 2**32).normal(size=8) for t in texts])
                          if texts else np.zeros((0, 8)) + 1)

    def embed_masks(self, image, masks):
        if len(masks) == 0:
            return np.zeros((0, 8), np.float32)
        mean = np.stack([image.rgb[m].mean(0) if m.any() else np.zeros(3) for m in masks])
        return self._unit(np.concatenate([mean, np.ones((len(masks), 5))], axis=1))


class MockDino(FeatureExtractor):
    family = "dino"

    @property
    def dim(self) -> int:
        return 4

    def dense(self, image):
        small = image.rgb[::4, ::4].astype(np.float32) / 255.0
        return np.concatenate([small, np.ones(small.shape[:2] + (1,), np.float32)], axis=2)


class MockSplatter(Splatter):
    """Dense all-pairs EWA splatting (every Gaussian at every pixel): fine for a few Gaussians in tests only."""

    def rasterize(self, means, quats, scales, opacities, colors, viewmats, Ks, width, height, *,
                  near_plane=0.01, far_plane=1e10, backgrounds=None):
        import torch

        outs, deps, alps, m2d = [], [], [], []
        ys, xs = torch.meshgrid(torch.arange(height) + 0.5, torch.arange(width) + 0.5, indexing="ij")
        for c in range(viewmats.shape[0]):
            pc = means @ viewmats[c, :3, :3].T + viewmats[c, :3, 3]
            z = pc[:, 2]
            vis = (z > near_plane) & (z < far_plane)
            zc = z.clamp(min=near_plane)
            uv = pc[:, :2] / zc[:, None] * torch.stack([Ks[c, 0, 0], Ks[c, 1, 1]]) + Ks[c, :2, 2]
            m2d.append(uv)
            q = quats / quats.norm(dim=1, keepdim=True)
            w_, x_, y_, z_ = q.unbind(1)
            R = torch.stack([1 - 2 * (y_ * y_ + z_ * z_), 2 * (x_ * y_ - w_ * z_), 2 * (x_ * z_ + w_ * y_),
                             2 * (x_ * y_ + w_ * z_), 1 - 2 * (x_ * x_ + z_ * z_), 2 * (y_ * z_ - w_ * x_),
                             2 * (x_ * z_ - w_ * y_), 2 * (y_ * z_ + w_ * x_), 1 - 2 * (x_ * x_ + y_ * y_)], 1).view(-1, 3, 3)
            M = viewmats[c, :3, :3] @ R * scales[:, None, :]
            cov = M @ M.transpose(1, 2)
            fx, fy = Ks[c, 0, 0], Ks[c, 1, 1]
            zero = torch.zeros_like(zc)
            J = torch.stack([fx / zc, zero, -fx * pc[:, 0] / zc**2, zero, fy / zc, -fy * pc[:, 1] / zc**2], 1).view(-1, 2, 3)
            cov2 = J @ cov @ J.transpose(1, 2) + 0.3 * torch.eye(2)
            inv = torch.linalg.inv(cov2)
            dx = xs[None] - uv[:, 0, None, None]
            dy = ys[None] - uv[:, 1, None, None]
            d2 = inv[:, 0, 0, None, None] * dx**2 + 2 * inv[:, 0, 1, None, None] * dx * dy + inv[:, 1, 1, None, None] * dy**2
            sig = torch.ones_like(zc)
            a = (opacities[:, None, None] * torch.exp(-0.5 * d2 / sig[:, None, None]) * vis[:, None, None]).clamp(max=0.99)
            order = torch.argsort(z)
            a = a[order]
            T = torch.cumprod(torch.cat([torch.ones_like(a[:1]), 1 - a[:-1]]), 0)
            w = a * T
            outs.append(torch.einsum("nhw,nd->hwd", w, colors[order]))
            alpha = w.sum(0)
            alps.append(alpha[..., None])
            deps.append((torch.einsum("nhw,n->hw", w, z[order]) / alpha.clamp(min=1e-10))[..., None])
        m = torch.stack(m2d)
        radii = (m[..., :1] * 0 + 3).int().repeat(1, 1, 2)
        return RasterOutput(torch.stack(outs), torch.stack(deps), torch.stack(alps),
                            {"means2d": m, "radii": radii, "width": width, "height": height, "n_cameras": viewmats.shape[0]})


class MockSelectorOptions(PluginOptions):
    answer: str = Field("handle", description="The part this mock always answers.")


class MockSelector(PartSelector):
    def __init__(self, o: MockSelectorOptions) -> None:
        self.o = o

    def select(self, object_phrase, task, vocabulary=None):
        return PartAnswer(self.o.answer, raw=self.o.answer, source="mock")


class NoOptions(PluginOptions):
    pass


@hookimpl
def gautoao_components():
    return [
        ComponentSpec("camera", "mock", MockCameraOptions, MockCamera, "mock camera (tests)"),
        ComponentSpec("arm", "mock", MockArmOptions, MockArm, "mock arm (tests)"),
        ComponentSpec("segmenter", "mock", NoOptions, lambda o: MockSegmenter(), "mock segmenter (tests)"),
        ComponentSpec("feature_extractor", "mock-clip", NoOptions, lambda o: MockClip(), "mock CLIP (tests)"),
        ComponentSpec("feature_extractor", "mock-dino", NoOptions, lambda o: MockDino(), "mock DINO (tests)"),
        ComponentSpec("splatter", "mock", NoOptions, lambda o: MockSplatter(), "mock splatter (tests)"),
        ComponentSpec("part_selector", "mock", MockSelectorOptions, MockSelector, "mock part selector (tests)"),
    ]
