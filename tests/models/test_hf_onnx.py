"""`gautoao export-onnx hf-*`: ONNX files from the tiny transformers checkpoints, read by the ONNX plugins.

Parity: the hf-* plugin (torch) and the matching ONNX plugin (onnxruntime) on the same checkpoint
and the same inputs agree within 1e-4 on embeddings and give identical masks.
"""

from __future__ import annotations

import numpy as np
import pytest
from gautoao_plugins.models.clip import BPE_FILE
from gautoao_plugins.models.dino import grid_size
from hf_tiny import save_clip
from test_hf_models import _amg, _masks

from gautoao_core.cli import main
from gautoao_core.types import LEVELS, ImageInput, Prompts


@pytest.fixture(scope="module")
def exported(hf_clip_dir, hf_dino_dir, hf_sam_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("hf_onnx")
    size = [str(s) for s in grid_size(45, 60, 40, 4)]
    assert main(["export-onnx", "hf-clip", "--model", str(hf_clip_dir), "--out", str(out)]) == 0
    assert main(["export-onnx", "hf-dino", "--model", str(hf_dino_dir), "--size", *size, "--out", str(out)]) == 0
    assert main(["export-onnx", "hf-sam", "--model", str(hf_sam_dir), "--out", str(out)]) == 0
    return out


def test_clip_onnx_matches_hf_clip(exported, hf_clip_dir, models_registry, rgb):
    hf = models_registry.create("feature_extractor", "hf-clip", {"model": str(hf_clip_dir)})
    ox = models_registry.create("feature_extractor", "clip-onnx", {
        "image_encoder": str(exported / "clip_image.onnx"), "text_encoder": str(exported / "clip_text.onnx"),
        "bpe_vocab": str(exported / BPE_FILE)})
    assert ox.tokenizer.context_length == 16 and ox.image_size == 32
    masks = _masks(*rgb.shape[:2], n=7)
    np.testing.assert_allclose(ox.embed_masks(ImageInput(rgb), masks), hf.embed_masks(ImageInput(rgb), masks), atol=1e-4)
    texts = ["the mug handle", "petals of the sunflower", "zebra"]  # 'zebra' is spelt from byte tokens
    np.testing.assert_allclose(ox.embed_text(texts), hf.embed_text(texts), atol=1e-4)


def test_dino_onnx_matches_hf_dino(exported, hf_dino_dir, models_registry, rgb):
    hf = models_registry.create("feature_extractor", "hf-dino", {"model": str(hf_dino_dir), "input_long_side": 40})
    ox = models_registry.create("feature_extractor", "dino-onnx", {"model": str(exported / "dino.onnx")})
    assert ox.patch == 4
    want = hf.dense(ImageInput(rgb))
    np.testing.assert_allclose(ox.dense(ImageInput(rgb)), want, atol=1e-4)


def test_sam_onnx_matches_hf_sam(exported, hf_sam_dir, models_registry, rgb):
    amg = _amg().model_dump()
    hf = models_registry.create("segmenter", "hf-sam", {"model": str(hf_sam_dir), "amg": amg})
    ox = models_registry.create("segmenter", "sam-onnx", {"encoder": str(exported / "sam_encoder.onnx"),
                                                          "decoder": str(exported / "sam_decoder.onnx"), "amg": amg})
    np.testing.assert_allclose(ox.embedding(rgb), hf.embedding(rgb).numpy(), atol=1e-4)
    pts = np.array([[5.0, 7.0], [30.0, 22.5], [59.0, 44.0]], np.float32)
    (lh, ih), (lo, io) = hf.mask_decoder(rgb)(pts), ox.mask_decoder(rgb)(pts)
    np.testing.assert_allclose(lo, lh, atol=1e-4)
    np.testing.assert_allclose(io, ih, atol=1e-4)
    a, b = hf.segment(ImageInput(rgb)), ox.segment(ImageInput(rgb))
    for lv in LEVELS:
        assert len(a.levels[lv]) > 0
        np.testing.assert_array_equal(a.levels[lv].masks, b.levels[lv].masks)
    prompts = Prompts(points=pts[:2], point_labels=np.array([1, 0]), box=np.array([2.0, 3.0, 50.0, 40.0]))
    pa, pb = hf.segment(ImageInput(rgb), prompts), ox.segment(ImageInput(rgb), prompts)
    for lv in LEVELS:
        np.testing.assert_array_equal(pa.levels[lv].masks, pb.levels[lv].masks)


def test_siglip_export_is_refused(tmp_path, bpe_file, capsys):
    folder = save_clip(tmp_path / "siglip", bpe_file, model_type="siglip")
    assert main(["export-onnx", "hf-clip", "--model", str(folder), "--out", str(tmp_path / "o")]) == 2
    assert "clip-onnx reads CLIP checkpoints only" in capsys.readouterr().err


def test_export_of_a_missing_checkpoint_names_the_fetch_command(tmp_path, capsys):
    assert main(["export-onnx", "hf-sam", "--model", "nobody-gautoao/sam", "--out", str(tmp_path)]) == 2
    assert "hf download nobody-gautoao/sam" in capsys.readouterr().err
