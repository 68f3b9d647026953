"""The mock plugins pass the contract kit, and the kit catches broken plugins."""

import numpy as np
import pytest

from gautoao_core import testing as kit
from gautoao_core.errors import NotConnectedError


def test_mocks_pass_the_kit(mock_registry):
    kit.check_camera(mock_registry.create("camera", "mock"))
    kit.check_arm(mock_registry.create("arm", "mock"))
    kit.check_segmenter(mock_registry.create("segmenter", "mock"))
    kit.check_feature_extractor(mock_registry.create("feature_extractor", "mock-clip"))
    kit.check_feature_extractor(mock_registry.create("feature_extractor", "mock-dino"))
    kit.check_splatter(mock_registry.create("splatter", "mock"))
    kit.check_part_selector(mock_registry.create("part_selector", "mock"))


def test_kit_catches_a_camera_that_ignores_its_lifecycle(mock_registry):
    cam = mock_registry.create("camera", "mock")
    cam.require_connected = lambda: None  # reads work without connect(): contract broken
    with pytest.raises(kit.ContractError, match="read\\(\\) before connect"):
        kit.check_camera(cam)


def test_kit_catches_an_arm_that_moves_past_its_limits(mock_registry):
    arm = mock_registry.create("arm", "mock")
    arm.check_target = lambda q: None  # skips the limit check
    with pytest.raises(kit.ContractError, match="beyond the upper limit"):
        kit.check_arm(arm)


def test_kit_catches_wrong_dtype_and_unnormalised_embeddings(mock_registry):
    cam = mock_registry.create("camera", "mock")
    orig = cam.read
    cam.read = lambda timeout_s=5.0: (lambda f: (setattr(f, "depth", f.depth.astype(np.float64)), f)[1])(orig())
    with pytest.raises(kit.ContractError, match="float32"):
        kit.check_camera(cam)
    clip = mock_registry.create("feature_extractor", "mock-clip")
    clip.embed_text = lambda texts: np.ones((len(texts), 8), np.float32)
    with pytest.raises(kit.ContractError, match="L2-normalised"):
        kit.check_feature_extractor(clip)


def test_kit_catches_splatter_without_gradients(mock_registry):
    s = mock_registry.create("splatter", "mock")
    real = s.rasterize

    def detached(*a, **k):
        out = real(*a, **k)
        out.colors = out.colors.detach()
        out.depths = out.depths.detach()
        out.alphas = out.alphas.detach()
        return out
    s.rasterize = detached
    with pytest.raises((kit.ContractError, RuntimeError)):
        kit.check_splatter(s)


def test_kit_checks_the_weighted_sums_of_real_splatters_and_catches_a_wrong_one():
    from gautoao_core.registry import load_registry

    reg = load_registry()
    for name in ("cpu", "torch-ref"):  # the cpu backend's own kernel, torch-ref the interface default
        kit.check_splatter(reg.create("splatter", name))
    s = reg.create("splatter", "cpu")
    real = s.weighted_sums
    s.weighted_sums = lambda *a, **k: real(*a, **k) * 1.01  # 1 % off: a weight applied twice somewhere
    with pytest.raises(kit.ContractError, match="weighted_sums differs"):
        kit.check_splatter(s)


def test_not_connected_message_names_the_fix(mock_registry):
    with pytest.raises(NotConnectedError, match="call connect\\(\\) first"):
        mock_registry.create("arm", "mock").state()
