"""CLIP plugins: tokenizer, per-mask preprocessing, torch and ONNX runtimes on a tiny CLIP."""

from __future__ import annotations

import gzip
import os

import numpy as np
import pytest
from gautoao_plugins.models import _common
from gautoao_plugins.models.clip import (
    ClipOnnxOptions,
    OnnxClipExtractor,
    OpenClipOptions,
    TorchClipExtractor,
    make_open_clip,
)
from gautoao_plugins.models.clip_preprocess import CLIP_MEAN, CLIP_STD, mask_batch, mask_crop
from gautoao_plugins.models.clip_tokenizer import ClipTokenizer, clean_text

from gautoao_core.errors import MissingDependencyError, PluginError, ShapeError
from gautoao_core.types import ImageInput

# ------------------------------------------------------------------------------------ tokenizer --

def test_tokenizer_layout_and_vocab(bpe_file):
    tok = ClipTokenizer(bpe_file, context_length=16)
    n_merges = len(gzip.open(bpe_file, "rt").read().strip().split("\n")) - 1
    assert tok.vocab_size == 512 + n_merges + 2
    assert (tok.sot_id, tok.eot_id) == (tok.vocab_size - 2, tok.vocab_size - 1)
    ids = tok(["a photo of a sunflower", "mug"])
    assert ids.shape == (2, 16) and ids.dtype == np.int64
    for row, text in zip(ids, ["a photo of a sunflower", "mug"], strict=True):
        n = len(tok.encode(text))
        assert row[0] == tok.sot_id and row[n + 1] == tok.eot_id and not row[n + 2:].any()


def test_tokenizer_merges_and_round_trip(bpe_file):
    tok = ClipTokenizer(bpe_file)
    for word in ["sunflower", "the", "gripper", "handle", "bouquet"]:
        pieces = [tok.decoder[i] for i in tok.encode(word)]
        assert "".join(pieces) == word + "</w>"          # BPE only regroups the symbols
        assert len(pieces) < len(word)                    # and the learned merges were applied
    text = "A photo of the  Sunflower stem, 123!"
    assert tok.decode(tok(text)[0]) == "a photo of the sunflower stem , 1 2 3 !"
    # characters never seen in the vocabulary fall back to their bytes and survive the round trip
    assert tok.decode(tok("naïve café 東京")[0]) == "naïve café 東京"
    assert clean_text("  HELLO&amp;amp;   world ") == "hello& world"


def test_tokenizer_truncates_keeping_eot(bpe_file):
    tok = ClipTokenizer(bpe_file, context_length=8)
    row = tok("the robot gripper holds the mug by its handle and the lid")[0]
    assert row.shape == (8,) and row[0] == tok.sot_id and row[-1] == tok.eot_id and (row[1:-1] != 0).all()


def test_tokenizer_file_errors(tmp_path):
    with pytest.raises(PluginError, match="not found"):
        ClipTokenizer(tmp_path / "missing.txt.gz")
    bad = tmp_path / "bad.txt"
    bad.write_text("header\na b c\n")
    with pytest.raises(PluginError, match="not a BPE merges file"):
        ClipTokenizer(bad)


# -------------------------------------------------------------------------------- preprocessing --

def test_mask_crop_cuts_out_boxes_and_centres():
    rgb = np.full((10, 12, 3), 200, np.uint8)
    rgb[..., 0] = np.arange(12)[None] * 10
    mask = np.zeros((10, 12), bool)
    mask[2:5, 3:8] = True          # box 3 rows x 5 cols
    mask[2, 3] = False             # a hole inside the box must come out black
    sq = mask_crop(rgb, mask)
    assert sq.shape == (5, 5, 3)
    assert not sq[0].any() and not sq[4].any()             # padding rows above/below (centred: offset 1)
    np.testing.assert_array_equal(sq[1:4, :, 0][1:], np.tile(np.arange(3, 8) * 10, (2, 1)))
    assert not sq[1, 0].any()                               # the hole
    assert mask_crop(rgb, np.zeros((10, 12), bool)).shape == (1, 1, 3)


def test_mask_batch_normalises_to_model_input():
    rgb = np.zeros((20, 30, 3), np.uint8)
    rgb[5:15, 5:25] = (255, 0, 0)
    masks = np.zeros((2, 20, 30), bool)
    masks[0, 5:15, 5:25] = True
    masks[1, 0:2, 0:2] = True      # all black pixels
    x = mask_batch(rgb, masks, size=24)
    assert x.shape == (2, 3, 24, 24) and x.dtype == np.float32
    black = -np.asarray(CLIP_MEAN, np.float32) / np.asarray(CLIP_STD, np.float32)
    np.testing.assert_allclose(x[1, :, 12, 12], black, rtol=1e-5)
    red = (np.array([1.0, 0.0, 0.0], np.float32) - CLIP_MEAN) / CLIP_STD
    np.testing.assert_allclose(x[0, :, 12, 12], red, rtol=1e-5)     # centre of the 20-wide crop
    np.testing.assert_allclose(x[0, :, 0, 12], black, rtol=1e-5)    # padding band above the 10-high crop
    with pytest.raises(ShapeError):
        mask_batch(rgb, masks[:, :10], size=24)


# ------------------------------------------------------------------------------------- runtimes --

def _masks(h, w):
    m = np.zeros((3, h, w), bool)
    m[0, 5:30, 10:40] = True
    m[1, 20:44, 30:59] = True
    m[2, :, :] = True
    return m


def _torch_extractor(tiny_clip):
    model, tok, _ = tiny_clip
    return TorchClipExtractor(model, tok, image_size=32)


def test_torch_clip_shapes_norms_and_masking(tiny_clip, rgb):
    ext = _torch_extractor(tiny_clip)
    masks = _masks(*rgb.shape[:2])
    emb = ext.embed_masks(ImageInput(rgb), masks)
    assert emb.shape == (3, 16) and emb.dtype == np.float32 and ext.dim == 16
    np.testing.assert_allclose(np.linalg.norm(emb, axis=1), 1.0, rtol=1e-5)
    assert ext.embed_masks(ImageInput(rgb), masks[:0]).shape == (0, 16)
    # pixels outside a mask do not matter; pixels inside do
    outside = rgb.copy()
    outside[~masks[0]] = 17
    np.testing.assert_allclose(ext.embed_masks(ImageInput(outside), masks[:1]), emb[:1], atol=1e-6)
    inside = rgb.copy()
    inside[masks[0]] = 17
    assert not np.allclose(ext.embed_masks(ImageInput(inside), masks[:1]), emb[:1], atol=1e-3)
    txt = ext.embed_text(["a sunflower stem", "a mug handle", "object"])
    assert txt.shape == (3, 16)
    np.testing.assert_allclose(np.linalg.norm(txt, axis=1), 1.0, rtol=1e-5)
    assert not np.allclose(txt[0], txt[1])
    with pytest.raises(ShapeError):
        ext.embed_masks(ImageInput(rgb), masks.astype(np.uint8))


def _onnx_options(tiny_clip, bpe_file, **kw):
    _, _, folder = tiny_clip
    return {"image_encoder": str(folder / "clip_image.onnx"), "text_encoder": str(folder / "clip_text.onnx"),
            "bpe_vocab": str(bpe_file), **kw}


def test_clip_onnx_matches_torch(tiny_clip, bpe_file, rgb, models_registry):
    ext = models_registry.create("feature_extractor", "clip-onnx", _onnx_options(tiny_clip, bpe_file, batch_size=2))
    assert isinstance(ext, OnnxClipExtractor)
    # sizes come from the exported model, not from the defaults (224 / 77)
    assert ext.image_size == 32 and ext.tokenizer.context_length == 16 and ext.dim == 16
    ref = _torch_extractor(tiny_clip)
    masks = _masks(*rgb.shape[:2])
    np.testing.assert_allclose(ext.embed_masks(ImageInput(rgb), masks), ref.embed_masks(ImageInput(rgb), masks), atol=1e-5)
    texts = ["a sunflower stem", "things", "a mug handle with a long description that is cut off"]
    np.testing.assert_allclose(ext.embed_text(texts), ref.embed_text(texts), atol=1e-5)
    assert ext.embed_masks(ImageInput(rgb), masks[:0]).shape == (0, 16)


def test_clip_onnx_identity_tracks_files_and_options(tiny_clip, bpe_file, tmp_path):
    import shutil

    _, _, folder = tiny_clip
    for name in ("clip_image.onnx", "clip_text.onnx"):
        shutil.copy(folder / name, tmp_path / name)
    opts = ClipOnnxOptions(image_encoder=str(tmp_path / "clip_image.onnx"), text_encoder=str(tmp_path / "clip_text.onnx"),
                           bpe_vocab=str(bpe_file))
    a = OnnxClipExtractor(opts).identity()
    assert a == OnnxClipExtractor(opts).identity()
    assert "sha256_head" in a and str(tmp_path / "clip_image.onnx") in a
    assert OnnxClipExtractor(opts.model_copy(update={"batch_size": 3})).identity() != a
    st = os.stat(tmp_path / "clip_text.onnx")
    os.utime(tmp_path / "clip_text.onnx", ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    assert OnnxClipExtractor(opts).identity() != a


def test_clip_onnx_missing_files_say_where(tiny_clip, bpe_file, tmp_path, models_registry, monkeypatch):
    monkeypatch.setenv(_common.MODELS_DIR_ENV, str(tmp_path))
    with pytest.raises(PluginError, match=r"not found at '.*clip_image.onnx'.*export-onnx clip"):
        models_registry.create("feature_extractor", "clip-onnx", {"bpe_vocab": str(bpe_file)})
    ok, reason = models_registry.get("feature_extractor", "clip-onnx").availability()
    assert not ok and str(tmp_path) in reason
    with pytest.raises(_common.MissingModelFileError, match="BPE vocabulary"):
        OnnxClipExtractor(ClipOnnxOptions(**{**_onnx_options(tiny_clip, bpe_file), "bpe_vocab": str(tmp_path / "no.gz")}))
    # the same options with existing files pass the registry's check
    assert models_registry.get("feature_extractor", "clip-onnx").availability(
        ClipOnnxOptions(**_onnx_options(tiny_clip, bpe_file))) == (True, "")


@pytest.mark.skipif(_common.has_module("open_clip"), reason="open_clip is installed here")
def test_open_clip_reports_missing_package(models_registry):
    ok, reason = models_registry.get("feature_extractor", "open-clip").availability()
    assert not ok and "open-clip-torch" in reason and "gautoao[clip]" in reason
    with pytest.raises(PluginError, match=r"pip install 'gautoao\[clip\]'"):
        models_registry.create("feature_extractor", "open-clip")
    with pytest.raises(MissingDependencyError) as info:
        make_open_clip(OpenClipOptions())
    assert info.value.extra == "clip"


def test_clip_onnx_fixed_batch_model_is_padded(tiny_clip, bpe_file, rgb, tmp_path):
    """An image encoder exported with a fixed batch of 2 still embeds 3 masks (last chunk padded)."""
    import shutil

    import torch
    from gautoao_plugins.models.export import _export

    model, tok, folder = tiny_clip

    class Image(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.m = model

        def forward(self, x):
            return self.m.encode_image(x)

    _export(Image(), (torch.zeros(2, 3, 32, 32),), tmp_path / "img2.onnx", ["pixel_values"], ["image_embeds"])
    shutil.copy(folder / "clip_text.onnx", tmp_path / "clip_text.onnx")
    ext = OnnxClipExtractor(ClipOnnxOptions(image_encoder=str(tmp_path / "img2.onnx"),
                                            text_encoder=str(tmp_path / "clip_text.onnx"), bpe_vocab=str(bpe_file)))
    assert ext._img_batch == 2
    masks = _masks(*rgb.shape[:2])
    np.testing.assert_allclose(ext.embed_masks(ImageInput(rgb), masks),
                               _torch_extractor(tiny_clip).embed_masks(ImageInput(rgb), masks), atol=1e-5)
    with pytest.raises(PluginError, match="fixed input size 32"):
        OnnxClipExtractor(ClipOnnxOptions(image_encoder=str(tmp_path / "img2.onnx"), image_size=64,
                                          text_encoder=str(tmp_path / "clip_text.onnx"), bpe_vocab=str(bpe_file)))
