"""DINO plugins: patch-grid features through torch and ONNX on a tiny DINOv2-style ViT."""

from __future__ import annotations

import numpy as np
import pytest
from gautoao_plugins.models import _common
from gautoao_plugins.models.dino import (
    DinoOnnxOptions,
    DinoTorchOptions,
    OnnxDinoExtractor,
    TorchDinoExtractor,
    grid_size,
    make_dino_torch,
    tokens_to_grid,
)

from gautoao_core.errors import MissingDependencyError, PluginError, ShapeError
from gautoao_core.types import ImageInput


def test_grid_size_keeps_aspect_in_patch_multiples():
    assert grid_size(45, 60, 32, 4) == (24, 32)
    assert grid_size(480, 640, 448, 14) == (336, 448)
    h, w = grid_size(100, 37, 50, 7)
    assert h % 7 == 0 and w % 7 == 0 and h == 49


def test_torch_dino_dense_grid(tiny_dino, rgb):
    model, _ = tiny_dino
    ext = TorchDinoExtractor(model, 4, model.num_prefix_tokens, input_long_side=32)
    feats = ext.dense(ImageInput(rgb))
    assert feats.shape == (6, 8, 24) and feats.dtype == np.float32 and ext.dim == 24
    assert feats.reshape(-1, 24).std(axis=0).mean() > 1e-3  # positions differ
    # a bigger input size gives a finer grid from the same model (dynamic positional embedding)
    assert TorchDinoExtractor(model, 4, model.num_prefix_tokens, input_long_side=64).dense(ImageInput(rgb)).shape == (12, 16, 24)


def test_dino_onnx_matches_torch(tiny_dino, rgb, models_registry):
    model, path = tiny_dino
    ext = models_registry.create("feature_extractor", "dino-onnx", {"model": str(path)})
    assert isinstance(ext, OnnxDinoExtractor) and ext.patch == 4 and ext.dim == 24
    ref = TorchDinoExtractor(model, 4, model.num_prefix_tokens, input_long_side=32).dense(ImageInput(rgb))
    got = ext.dense(ImageInput(rgb))
    assert got.shape == (6, 8, 24)
    np.testing.assert_allclose(got, ref, atol=1e-4)
    # the exported input size is fixed: any image is resized to it
    assert ext.dense(ImageInput(rgb[:30, :30])).shape == (6, 8, 24)
    assert "sha256_head" in ext.identity()


def test_dino_onnx_needs_patch_size_without_metadata(tiny_dino, tmp_path):
    import onnx

    _, path = tiny_dino
    m = onnx.load(str(path))
    del m.metadata_props[:]
    bare = tmp_path / "bare.onnx"
    onnx.save(m, str(bare))
    with pytest.raises(PluginError, match="patch_size"):
        OnnxDinoExtractor(DinoOnnxOptions(model=str(bare)))
    assert OnnxDinoExtractor(DinoOnnxOptions(model=str(bare), patch_size=4)).patch == 4


def test_dino_errors(tmp_path, models_registry, monkeypatch):
    with pytest.raises(ShapeError, match="patch tokens"):
        tokens_to_grid(np.zeros((1, 10, 4), np.float32), 1, 2, 2)
    monkeypatch.setenv(_common.MODELS_DIR_ENV, str(tmp_path))
    with pytest.raises(PluginError, match=r"DINO ONNX file not found at '.*dino.onnx'.*export-onnx dino"):
        models_registry.create("feature_extractor", "dino-onnx")


@pytest.mark.skipif(_common.has_module("timm"), reason="timm is installed here")
def test_dino_torch_reports_missing_package(models_registry):
    ok, reason = models_registry.get("feature_extractor", "dino-torch").availability()
    assert not ok and "'timm'" in reason and "gautoao[dino]" in reason
    with pytest.raises(MissingDependencyError) as info:
        make_dino_torch(DinoTorchOptions())
    assert info.value.extra == "dino"
