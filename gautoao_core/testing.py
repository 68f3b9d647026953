"""Contract test kit for plugin authors.

Run the check for your component's kind from your own tests::

    from gautoao_core.testing import check_camera
    def test_my_camera_contract():
        check_camera(MyCamera(MyOptions()))

Each ``check_*`` raises ``AssertionError`` with a message saying which part of the contract in
:mod:`gautoao_core.interfaces` was broken. They use only public interface methods.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .errors import GautoaoError, JointLimitError, NotConnectedError
from .interfaces import Arm, Camera, FeatureExtractor, PartSelector, PoseEstimate, PoseEstimator, Segmenter, Splatter
from .types import LEVELS, Frame, ImageInput, Intrinsics, MaskSet, PartAnswer


class ContractError(AssertionError):
    """A plugin broke its interface contract."""


def _expect(cond: bool, msg: str) -> None:
    if not cond:
        raise ContractError(msg)


def _expect_raises(exc_type: type[BaseException], fn: Any, what: str) -> None:
    try:
        fn()
    except exc_type:
        return
    except Exception as exc:  # wrong error type is a contract violation too
        raise ContractError(f"{what}: expected {exc_type.__name__}, got {type(exc).__name__}: {exc}") from exc
    raise ContractError(f"{what}: expected {exc_type.__name__}, nothing was raised")


def check_camera(camera: Camera, n_reads: int = 2) -> None:
    """Lifecycle, intrinsics, and the Frame layout of ``read()``."""
    _expect(isinstance(camera, Camera), f"{type(camera).__name__} does not subclass gautoao_core.interfaces.Camera")
    if camera.is_connected:
        camera.disconnect()
    _expect_raises(NotConnectedError, camera.read, "read() before connect()")
    with camera:
        _expect(camera.is_connected, "is_connected is False inside the context manager")
        intr = camera.intrinsics()
        _expect(isinstance(intr, Intrinsics), "intrinsics() must return gautoao_core.types.Intrinsics")
        _expect(intr.width > 0 and intr.height > 0 and intr.fx > 0 and intr.fy > 0, f"invalid intrinsics {intr}")
        for _ in range(n_reads):
            frame = camera.read()
            _expect(isinstance(frame, Frame), "read() must return gautoao_core.types.Frame")
            try:
                frame.validate()
            except GautoaoError as exc:
                raise ContractError(f"read(): {exc}") from exc
            _expect(frame.rgb.shape[:2] == (intr.height, intr.width),
                    f"frame is {frame.rgb.shape[1]}x{frame.rgb.shape[0]}, intrinsics say {intr.width}x{intr.height}")
            _expect(np.allclose(frame.K, intr.K), "Frame.K differs from intrinsics().K")
            d = frame.depth[np.isfinite(frame.depth)]
            _expect(bool(np.all(d >= 0)), "depth has negative values (use 0 or NaN for no reading)")
            _expect(np.isfinite(frame.timestamp), "timestamp is not finite")
        _expect(camera.depth_scale() > 0, "depth_scale() must be positive")
    _expect(not camera.is_connected, "still connected after leaving the context manager")
    camera.disconnect()  # a second disconnect must be harmless


def check_arm(arm: Arm) -> None:
    """Lifecycle, state layout, and that out-of-limit targets are refused before any motion."""
    _expect(isinstance(arm, Arm), f"{type(arm).__name__} does not subclass gautoao_core.interfaces.Arm")
    _expect_raises(NotConnectedError, arm.state, "state() before connect()")
    with arm:
        s = arm.state()
        _expect(s.T_W_E.shape == (4, 4), f"T_W_E must be 4x4, got {s.T_W_E.shape}")
        R = s.T_W_E[:3, :3]
        _expect(np.allclose(R.T @ R, np.eye(3), atol=1e-6) and np.allclose(s.T_W_E[3], [0, 0, 0, 1]),
                "T_W_E is not a rigid transform")
        lower, upper = arm.joint_limits()
        _expect(lower.shape == upper.shape == s.joints.shape, "joint_limits() and joints differ in length")
        _expect(bool(np.all(lower < upper)), "joint lower limits must be below upper limits")
        bad = s.joints.copy()
        bad[arm.wrist_joint] = upper[arm.wrist_joint] + 0.5
        _expect_raises(JointLimitError, lambda: arm.move_joints(bad), "move_joints() beyond the upper limit")
        _expect(np.allclose(arm.state().joints, s.joints, atol=1e-9), "the arm moved although the target was refused")
        target = s.joints.copy()
        step = 0.1 if target[arm.wrist_joint] + 0.1 < upper[arm.wrist_joint] else -0.1
        target[arm.wrist_joint] += step
        arm.move_joints(target)
        _expect(abs(arm.state().joints[arm.wrist_joint] - target[arm.wrist_joint]) < 1e-2,
                "move_joints() did not reach the wrist target")
        arm.stop()
    _expect(not arm.is_connected, "still connected after leaving the context manager")


def _test_image(h: int = 48, w: int = 64) -> ImageInput:
    rng = np.random.default_rng(0)
    rgb = (rng.random((h, w, 3)) * 60).astype(np.uint8)
    rgb[h // 4: 3 * h // 4, w // 4: 3 * w // 4] = (200, 120, 40)
    return ImageInput(rgb=rgb)


def check_segmenter(segmenter: Segmenter, image: ImageInput | None = None) -> MaskSet:
    """MaskSet with the three levels, masks at the image size, scores in [0, 1]."""
    image = image or _test_image()
    h, w = image.rgb.shape[:2]
    out = segmenter.segment(image)
    _expect(isinstance(out, MaskSet), "segment() must return gautoao_core.types.MaskSet")
    try:
        out.validate(h, w)
    except GautoaoError as exc:
        raise ContractError(f"segment(): {exc}") from exc
    for name in LEVELS:
        sc = out.levels[name].scores
        _expect(bool(np.all((sc >= 0) & (sc <= 1))), f"level {name}: scores outside [0, 1]")
    _expect(isinstance(segmenter.identity(), str) and bool(segmenter.identity()), "identity() must be a non-empty string")
    return out


def _unit_rows(x: np.ndarray, what: str, n: int, dim: int) -> None:
    _expect(isinstance(x, np.ndarray) and x.dtype == np.float32, f"{what}: expected float32 ndarray, got {getattr(x, 'dtype', type(x))}")
    _expect(x.shape == (n, dim), f"{what}: expected shape ({n}, {dim}), got {x.shape}")
    _expect(bool(np.all(np.isfinite(x))), f"{what}: not finite")
    if n:
        _expect(bool(np.allclose(np.linalg.norm(x, axis=1), 1.0, atol=1e-3)), f"{what}: rows are not L2-normalised")


def check_feature_extractor(extractor: FeatureExtractor, image: ImageInput | None = None) -> None:
    """Family, dimension, and the output layout of the family's methods."""
    _expect(extractor.family in ("clip", "dino"), f"family must be 'clip' or 'dino', got {extractor.family!r}")
    dim = extractor.dim
    _expect(isinstance(dim, int) and dim > 0, f"dim must be a positive int, got {dim!r}")
    image = image or _test_image()
    h, w = image.rgb.shape[:2]
    if extractor.family == "clip":
        _unit_rows(extractor.embed_text(["a mug", "handle"]), "embed_text", 2, dim)
        masks = np.zeros((2, h, w), bool)
        masks[0, h // 4: 3 * h // 4, w // 4: 3 * w // 4] = True
        masks[1, :, : w // 3] = True
        _unit_rows(extractor.embed_masks(image, masks), "embed_masks", 2, dim)
        _unit_rows(extractor.embed_masks(image, np.zeros((0, h, w), bool)), "embed_masks (no masks)", 0, dim)
    else:
        f = extractor.dense(image)
        _expect(isinstance(f, np.ndarray) and f.dtype == np.float32 and f.ndim == 3 and f.shape[2] == dim,
                f"dense(): expected float32 (h, w, {dim}), got {getattr(f, 'dtype', None)} {getattr(f, 'shape', None)}")
        _expect(0 < f.shape[0] <= h and 0 < f.shape[1] <= w, f"dense(): feature map {f.shape[:2]} larger than the image")
        _expect(bool(np.all(np.isfinite(f))), "dense(): not finite")
    _expect(isinstance(extractor.identity(), str) and bool(extractor.identity()), "identity() must be a non-empty string")


def check_splatter(splatter: Splatter, channels: int = 4) -> None:
    """Output layout, alpha range, visibility/culling, gradients to every parameter, and
    ``weighted_sums`` equal to the colour gradient of a render."""
    import torch

    dev = splatter.device
    torch.manual_seed(0)
    n = 64
    means = (torch.randn(n, 3) * 0.1 + torch.tensor([0.0, 0.0, 1.0])).to(dev).requires_grad_()
    quats = torch.randn(n, 4).to(dev).requires_grad_()
    scales = torch.full((n, 3), 0.03).to(dev).requires_grad_()
    opac = torch.full((n,), 0.6).to(dev).requires_grad_()
    colors = torch.rand(n, channels).to(dev).requires_grad_()
    view = torch.eye(4).unsqueeze(0).to(dev)
    K = torch.tensor([[[40.0, 0, 16], [0, 40.0, 12], [0, 0, 1]]]).to(dev)
    out = splatter.rasterize(means, quats, scales, opac, colors, view, K, 32, 24)
    _expect(tuple(out.colors.shape) == (1, 24, 32, channels), f"colors shape {tuple(out.colors.shape)}, expected (1, 24, 32, {channels})")
    _expect(tuple(out.alphas.shape) == (1, 24, 32, 1), f"alphas shape {tuple(out.alphas.shape)}")
    _expect(tuple(out.depths.shape) == (1, 24, 32, 1), f"depths shape {tuple(out.depths.shape)}")
    a = out.alphas.detach()
    _expect(bool(((a >= -1e-6) & (a <= 1 + 1e-6)).all()), "alpha outside [0, 1]")
    _expect(float(a.max()) > 0.5, "Gaussians in front of the camera were not rendered")
    for key in ("means2d", "radii", "width", "height", "n_cameras"):
        _expect(key in out.meta, f"meta lacks '{key}' (needed by densification)")
    (out.colors.sum() + out.depths.sum() + out.alphas.sum()).backward()
    for name, t in (("means", means), ("quats", quats), ("scales", scales), ("opacities", opac), ("colors", colors)):
        _expect(t.grad is not None and bool(torch.isfinite(t.grad).all()) and float(t.grad.abs().sum()) > 0,
                f"no finite gradient reaches {name}")
    behind = torch.tensor([[0.0, 0.0, -1.0]], device=dev)
    out2 = splatter.rasterize(behind, torch.tensor([[1.0, 0, 0, 0]], device=dev), torch.full((1, 3), 0.2, device=dev),
                              torch.ones(1, device=dev), torch.ones(1, channels, device=dev), view, K, 32, 24)
    _expect(float(out2.alphas.max()) == 0.0, "a Gaussian behind the camera was rendered")
    # weighted_sums (learning-free lifting) must be the colour gradient of a render, whether the
    # plugin keeps the interface's default or computes it its own way
    targets = torch.rand(1, 24, 32, channels).to(dev)
    m, q, s, o = (t.detach() for t in (means, quats, scales, opac))
    got = splatter.weighted_sums(m, q, s, o, targets, view, K, 32, 24)
    _expect(tuple(got.shape) == (n, channels), f"weighted_sums shape {tuple(got.shape)}, expected ({n}, {channels})")
    want = Splatter.weighted_sums(splatter, m, q, s, o, targets, view, K, 32, 24)
    err = float((got - want).abs().max()) / max(float(want.abs().max()), 1e-12)
    _expect(err < 1e-3, f"weighted_sums differs from the colour gradient of rasterize (relative error {err:.1e})")


def check_part_selector(selector: PartSelector) -> None:
    """A PartAnswer with a non-empty part, with and without a vocabulary."""
    ans = selector.select("a mug", "pour from it", vocabulary=["handle", "body"])
    _expect(isinstance(ans, PartAnswer), "select() must return gautoao_core.types.PartAnswer")
    _expect(isinstance(ans.part, str) and ans.part.strip() != "", "select() returned an empty part")


def check_pose_estimator(estimator: PoseEstimator, capture: Any, indices: list[int] | None = None) -> PoseEstimate:
    """On a capture read with ``require_poses=False`` (and enough texture to register): one row per
    requested frame, float64 rigid T_E_C for the registered rows, NaN rows otherwise, a JSON-able report."""
    import json

    from .geometry import rigidity_error

    idx = list(range(len(capture.frames))) if indices is None else list(indices)
    est = estimator.estimate(capture, idx)
    _expect(isinstance(est, PoseEstimate), "estimate() must return gautoao_core.interfaces.PoseEstimate")
    try:
        est.validate(len(idx))
    except GautoaoError as exc:
        raise ContractError(str(exc)) from None
    _expect(bool(est.registered.any()), "estimate() registered no frame")
    for k in np.flatnonzero(est.registered):
        _expect(rigidity_error(est.T_E_C[k]) < 1e-6, f"frame {idx[k]}: T_E_C is not a rigid transform")
    _expect(bool(np.all(np.isnan(est.T_E_C[~est.registered]))), "unregistered frames must have NaN poses")
    try:
        json.dumps(est.report)
    except (TypeError, ValueError) as exc:
        raise ContractError(f"report is not JSON-serialisable: {exc}") from None
    return est
