"""SAM plugins: prompted and automatic three-level masks through torch and ONNX on a tiny SAM."""

from __future__ import annotations

import numpy as np
import pytest
from gautoao_plugins.models import _common
from gautoao_plugins.models.sam import (
    OnnxSamSegmenter,
    SamOnnxOptions,
    SamTorchOptions,
    TorchSamSegmenter,
    make_sam_torch,
    resized_shape,
    sam_input,
)

from gautoao_core.errors import MissingDependencyError, PluginError, ShapeError
from gautoao_core.masks import AmgOptions, DedupOptions
from gautoao_core.types import LEVELS, ImageInput, Prompts

# the tiny model's predicted IoUs are random: accept every output so the whole path runs
LOOSE = AmgOptions(points_per_side=4, points_per_batch=5, pred_iou_thresh=0.0, stability_thresh=0.0, min_area=1,
                   dedup=DedupOptions(score_thresh=0.0))


def _onnx(tiny_sam, amg=LOOSE):
    _, folder = tiny_sam
    return OnnxSamSegmenter(SamOnnxOptions(encoder=str(folder / "sam_encoder.onnx"),
                                           decoder=str(folder / "sam_decoder.onnx"), amg=amg))


def test_sam_input_resizes_normalises_pads():
    rgb = np.full((45, 60, 3), 255, np.uint8)
    assert resized_shape(45, 60, 64) == (48, 64)
    x = sam_input(rgb, 64)
    assert x.shape == (1, 3, 64, 64) and x.dtype == np.float32
    np.testing.assert_allclose(x[0, :, 0, 0], (255 - np.array([123.675, 116.28, 103.53])) / np.array([58.395, 57.12, 57.375]), rtol=1e-5)
    assert not x[0, :, 48:].any()  # zero padding below the resized image


def test_decoders_agree_between_torch_and_onnx(tiny_sam, rgb):
    sam, _ = tiny_sam
    t, o = TorchSamSegmenter(sam, LOOSE), _onnx(tiny_sam)
    np.testing.assert_allclose(o.embedding(rgb), t.embedding(rgb).numpy(), atol=1e-5)
    pts = np.array([[5.0, 7.0], [30.0, 22.5], [59.0, 44.0]], np.float32)
    lt, it = t.mask_decoder(rgb)(pts)
    lo, io = o.mask_decoder(rgb)(pts)
    assert lt.shape == lo.shape == (3, 3, 45, 60) and it.shape == io.shape == (3, 3)
    np.testing.assert_allclose(lo, lt, atol=1e-4)
    np.testing.assert_allclose(io, it, atol=1e-5)
    # a decoder with a fixed batch of 1 (segment-anything's own export) is run prompt by prompt
    o._batch1 = True
    lb, ib = o.mask_decoder(rgb)(pts)
    np.testing.assert_allclose(lb, lo, atol=1e-5)
    np.testing.assert_allclose(ib, io, atol=1e-6)


@pytest.mark.parametrize("prompts", [
    Prompts(points=np.array([[20.0, 15.0]]), point_labels=np.array([1])),
    Prompts(points=np.array([[20.0, 15.0], [50.0, 40.0]]), point_labels=np.array([1, 0])),
    Prompts(box=(10.0, 5.0, 40.0, 30.0)),
    Prompts(points=np.array([[20.0, 15.0]]), box=(10.0, 5.0, 40.0, 30.0)),
])
def test_prompted_segmentation_both_runtimes(tiny_sam, rgb, prompts):
    sam, _ = tiny_sam
    t = TorchSamSegmenter(sam, LOOSE).segment(ImageInput(rgb), prompts)
    o = _onnx(tiny_sam).segment(ImageInput(rgb), prompts)
    for level in LEVELS:
        mt, mo = t.levels[level], o.levels[level]
        assert mt.masks.shape == (1, 45, 60) and mt.masks.dtype == np.bool_
        assert 0.0 <= mt.scores[0] <= 1.0
        assert (mt.masks != mo.masks).mean() < 1e-3
        np.testing.assert_allclose(mo.scores, mt.scores, atol=1e-3)
    # the prompt matters: a different box gives different masks
    other = TorchSamSegmenter(sam, LOOSE).segment(ImageInput(rgb), Prompts(box=(0.0, 0.0, 59.0, 44.0)))
    assert any((other.levels[lv].masks != t.levels[lv].masks).any() for lv in LEVELS)


def test_automatic_masks_both_runtimes(tiny_sam, rgb):
    sam, _ = tiny_sam
    t = TorchSamSegmenter(sam, LOOSE).segment(ImageInput(rgb))
    o = _onnx(tiny_sam).segment(ImageInput(rgb))
    assert set(t.levels) == set(LEVELS)
    assert sum(len(lm) for lm in t.levels.values()) > 0
    for level in LEVELS:
        mt, mo = t.levels[level], o.levels[level]
        assert mt.masks.shape[1:] == (45, 60) and len(mt) <= 16
        assert len(mt) == len(mo)
        assert (mt.masks != mo.masks).mean() < 1e-3
        assert (np.diff(mt.scores) <= 0).all()  # kept in score order
    # default thresholds: the random model's outputs do not pass the 0.7 predicted-IoU filter or do;
    # either way every level exists and masks are bool at image size
    d = TorchSamSegmenter(sam, AmgOptions(points_per_side=2)).segment(ImageInput(rgb))
    d.validate(45, 60)


def test_embedding_is_cached_per_image(tiny_sam, rgb):
    seg = _onnx(tiny_sam)
    calls = []
    orig = seg._embed
    seg._embed = lambda x: calls.append(1) or orig(x)
    seg.segment(ImageInput(rgb), Prompts(points=np.array([[3.0, 3.0]])))
    seg.segment(ImageInput(rgb), Prompts(box=(1.0, 1.0, 9.0, 9.0)))
    assert len(calls) == 1
    seg.segment(ImageInput(rgb[::-1].copy()), Prompts(points=np.array([[3.0, 3.0]])))
    assert len(calls) == 2


def test_prompt_errors(tiny_sam, rgb):
    seg = _onnx(tiny_sam)
    with pytest.raises(ShapeError, match="point_labels"):
        seg.segment(ImageInput(rgb), Prompts(points=np.array([[1.0, 2.0]]), point_labels=np.array([2])))
    with pytest.raises(ShapeError, match="box"):
        seg.segment(ImageInput(rgb), Prompts(box=(10.0, 10.0, 5.0, 20.0)))


def test_sam_onnx_registry_identity_and_missing_files(tiny_sam, tmp_path, models_registry, monkeypatch):
    _, folder = tiny_sam
    opts = {"encoder": str(folder / "sam_encoder.onnx"), "decoder": str(folder / "sam_decoder.onnx")}
    seg = models_registry.create("segmenter", "sam-onnx", opts)
    ident = seg.identity()
    assert "sam_decoder.onnx" in ident and "sha256_head" in ident
    other = models_registry.create("segmenter", "sam-onnx", {**opts, "amg": {"points_per_side": 8}})
    assert other.identity() != ident
    monkeypatch.setenv(_common.MODELS_DIR_ENV, str(tmp_path))
    with pytest.raises(PluginError, match=r"not found at '.*sam_encoder.onnx'.*export-onnx sam"):
        models_registry.create("segmenter", "sam-onnx")
    bad = tmp_path / "broken.onnx"
    bad.write_bytes(b"not an onnx file")
    with pytest.raises(PluginError, match="cannot load ONNX"):
        OnnxSamSegmenter(SamOnnxOptions(encoder=str(bad), decoder=opts["decoder"]))


@pytest.mark.skipif(_common.has_module("segment_anything"), reason="segment_anything is installed here")
def test_sam_torch_reports_missing_package(models_registry):
    ok, reason = models_registry.get("segmenter", "sam-torch").availability()
    assert not ok and "segment-anything" in reason and "gautoao[sam]" in reason
    with pytest.raises(MissingDependencyError) as info:
        make_sam_torch(SamTorchOptions())
    assert info.value.extra == "sam"


def test_segment_anything_style_onnx_layout(tiny_sam, rgb, tmp_path):
    """The layout of segment-anything's own export: HWC 0-255 encoder input with in-graph
    preprocessing, a decoder with a fixed batch of 1 and all four mask tokens (first = single-mask)."""
    import torch
    import torch.nn.functional as F
    from gautoao_plugins.models.export import _export, sam_decoder_module

    sam, _ = tiny_sam
    s = sam.image_encoder.img_size

    class HwcEncoder(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.sam = sam

        def forward(self, x):  # (h, w, 3) float 0-255, already resized
            x = ((x - self.sam.pixel_mean.view(1, 1, 3)) / self.sam.pixel_std.view(1, 1, 3)).permute(2, 0, 1)
            x = F.pad(x, (0, s - x.shape[2], 0, s - x.shape[1]))
            return self.sam.image_encoder(x.unsqueeze(0))

    class FourMasks(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.dec = sam_decoder_module(sam)

        def forward(self, *args):
            up, iou, low = self.dec(*args)
            return torch.cat([up[:, :1] * 0 - 5, up], 1), torch.cat([iou[:, :1] * 0, iou], 1), low

    _export(HwcEncoder(), (torch.zeros(48, 64, 3),), tmp_path / "enc.onnx", ["input_image"], ["image_embeddings"],
            {"input_image": {0: "h", 1: "w"}})
    args = (torch.randn(1, 16, 8, 8), torch.rand(1, 2, 2) * s, torch.tensor([[1.0, -1.0]]), torch.zeros(1, 1, 32, 32),
            torch.tensor([0.0]), torch.tensor([48.0, 64.0]))
    names = ["image_embeddings", "point_coords", "point_labels", "mask_input", "has_mask_input", "orig_im_size"]
    _export(FourMasks(), args, tmp_path / "dec.onnx", names, ["masks", "iou_predictions", "low_res_masks"],
            {"point_coords": {1: "num_points"}, "point_labels": {1: "num_points"}})
    seg = OnnxSamSegmenter(SamOnnxOptions(encoder=str(tmp_path / "enc.onnx"), decoder=str(tmp_path / "dec.onnx"),
                                          encoder_size=s, amg=LOOSE))
    assert seg._batch1 and not seg._enc_pad and seg.img_size == s
    ref = TorchSamSegmenter(sam, LOOSE)
    np.testing.assert_allclose(seg.embedding(rgb), ref.embedding(rgb).numpy(), atol=1e-4)
    pts = np.array([[5.0, 7.0], [30.0, 22.5]], np.float32)
    lo, io = seg.mask_decoder(rgb)(pts)
    lt, it = ref.mask_decoder(rgb)(pts)
    np.testing.assert_allclose(lo, lt, atol=1e-3)
    np.testing.assert_allclose(io, it, atol=1e-5)
