"""`gautoao export-onnx`: the command path with tiny models injected in place of the real loaders."""

from __future__ import annotations

import numpy as np
import pytest
from gautoao_plugins.models import _common, clip, dino, sam

from gautoao_core.cli import main
from gautoao_core.types import ImageInput


@pytest.mark.skipif(_common.has_module("open_clip") or _common.has_module("timm") or _common.has_module("segment_anything"),
                    reason="a torch model package is installed here")
@pytest.mark.parametrize("model,extra", [("clip", "clip"), ("dino", "dino"), ("sam", "sam")])
def test_export_without_package_names_the_extra(model, extra, tmp_path, capsys):
    assert main(["export-onnx", model, "--out", str(tmp_path)]) == 2
    assert f"pip install 'gautoao[{extra}]'" in capsys.readouterr().err


def test_export_clip_command_writes_loadable_files(tiny_clip, bpe_file, tmp_path, monkeypatch, models_registry, rgb):
    model, tok, _ = tiny_clip
    seen = {}

    def fake_loader(opts):  # stands in for OpenCLIP: the tiny model, the command's options recorded
        seen.update(opts.model_dump())
        return clip.TorchClipExtractor(model, tok, image_size=32)

    monkeypatch.setattr(clip, "make_open_clip", fake_loader)
    model.context_length = 16
    try:
        assert main(["export-onnx", "clip", "--model", "ViT-X", "--pretrained", "tag", "--out", str(tmp_path)]) == 0
    finally:
        del model.context_length
    assert seen["model_name"] == "ViT-X" and seen["pretrained"] == "tag"
    ext = models_registry.create("feature_extractor", "clip-onnx", {
        "image_encoder": str(tmp_path / "clip_image.onnx"), "text_encoder": str(tmp_path / "clip_text.onnx"),
        "bpe_vocab": str(bpe_file)})
    assert ext.embed_text(["stem"]).shape == (1, 16) and ext.tokenizer.context_length == 16


def test_export_dino_and_sam_commands(tiny_dino, tiny_sam, tmp_path, monkeypatch, models_registry, rgb, capsys):
    vit, _ = tiny_dino
    tsam, _ = tiny_sam
    monkeypatch.setattr(dino, "make_dino_torch", lambda o: dino.TorchDinoExtractor(vit, 4, vit.num_prefix_tokens, 32))
    monkeypatch.setattr(sam, "make_sam_torch", lambda o: sam.TorchSamSegmenter(tsam))
    assert main(["export-onnx", "dino", "--size", "16", "20", "--out", str(tmp_path)]) == 0
    assert main(["export-onnx", "dino", "--size", "15", "20", "--out", str(tmp_path)]) == 2
    assert "multiples of the model's patch size 4" in capsys.readouterr().err
    ext = models_registry.create("feature_extractor", "dino-onnx", {"model": str(tmp_path / "dino.onnx")})
    assert ext.dense(ImageInput(rgb)).shape == (4, 5, 24)
    monkeypatch.setenv(_common.MODELS_DIR_ENV, str(tmp_path / "models"))
    assert main(["export-onnx", "sam"]) == 0  # default output: the default model folder
    seg = models_registry.create("segmenter", "sam-onnx")  # found there with the default options
    ms = seg.segment(ImageInput(rgb), None)
    ms.validate(*rgb.shape[:2])
    assert np.all([lm.masks.dtype == np.bool_ for lm in ms.levels.values()])
    assert "wrote decoder" in capsys.readouterr().out
