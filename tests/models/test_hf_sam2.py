"""hf-sam on a tiny random SAM 2 checkpoint (Sam2Model), loaded through the plugin; the reference is
a direct transformers call with transformers' own SAM 2 prompt scaling (Sam2Processor). Its mask
post-processing (Sam2ImageProcessor.post_process_masks: a bilinear resize of the logits to the image,
threshold 0) lives in a module that imports torchvision, so the test spells it out."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gautoao_plugins.models.hf_sam import HfSam2Segmenter, sam2_input
from hf_tiny import SAM2_SIZE
from test_hf_models import _amg

from gautoao_core.errors import GautoaoError
from gautoao_core.types import LEVELS, ImageInput, Prompts


@pytest.mark.parametrize("with_box", [False, True])
def test_sam2_prompted_masks_match_transformers(with_box, hf_sam2_dir, models_registry, rgb):
    import torch.nn.functional as F
    from transformers import Sam2Model
    from transformers.models.sam2.processing_sam2 import Sam2Processor

    seg = models_registry.create("segmenter", "hf-sam", {"model": str(hf_sam2_dir)})
    assert isinstance(seg, HfSam2Segmenter) and seg.img_size == SAM2_SIZE
    h, w = rgb.shape[:2]
    pts = np.array([[20.0, 15.0], [40.0, 30.0]], np.float32)
    box = np.array([5.0, 4.0, 50.0, 40.0], np.float32) if with_box else None
    got = seg.segment(ImageInput(rgb), Prompts(points=pts, point_labels=np.array([1, 0]), box=box))

    model = Sam2Model.from_pretrained(hf_sam2_dir).eval()
    # transformers' own scaling (unbound: building its processor needs torchvision)
    points = Sam2Processor._normalize_coordinates(None, SAM2_SIZE, torch.from_numpy(pts), (h, w))
    boxes = None if box is None else Sam2Processor._normalize_coordinates(None, SAM2_SIZE, torch.from_numpy(box)[None],
                                                                          (h, w), is_bounding_box=True)
    with torch.no_grad():
        emb = model.get_image_embeddings(torch.from_numpy(sam2_input(rgb, SAM2_SIZE)))
        for a, b in zip(seg.embedding(rgb), emb, strict=True):
            np.testing.assert_allclose(a.numpy(), b.numpy(), atol=1e-5)
        out = model(image_embeddings=emb, input_points=points[None, None], input_labels=torch.tensor([[[1, 0]]]),
                    input_boxes=None if boxes is None else boxes[None], multimask_output=True)
    want = (F.interpolate(out.pred_masks[0], (h, w), mode="bilinear", align_corners=False) > 0)[0].numpy()
    assert want.mean() > 0.05 and want.mean() < 0.95  # masks with edges, not all or nothing
    for k, lv in enumerate(LEVELS):
        mismatch = np.mean(got.levels[lv].masks[0] != want[k])
        assert mismatch < 1e-3  # the same bilinear resize of the same logits; only ties at 0 may differ
    # an anisotropic frame: prompts scale per axis (SAM 2 resizes to a square without keeping the aspect)
    np.testing.assert_allclose(seg.prompt_scale(h, w), [SAM2_SIZE / w, SAM2_SIZE / h])


def test_sam2_automatic_masks_at_three_levels(hf_sam2_dir, models_registry, rgb):
    seg = models_registry.create("segmenter", "hf-sam", {"model": str(hf_sam2_dir), "amg": _amg().model_dump()})
    ms = seg.segment(ImageInput(rgb))
    for lv in LEVELS:
        lm = ms.levels[lv]
        assert len(lm) > 0 and lm.masks.dtype == np.bool_ and lm.masks.shape[1:] == rgb.shape[:2]


def test_sam2_is_refused_by_export_onnx(hf_sam2_dir, tmp_path):
    from gautoao_plugins.models.hf_export import export_checkpoint

    with pytest.raises(GautoaoError, match="SAM 2 checkpoint"):
        export_checkpoint("hf-sam", str(hf_sam2_dir), tmp_path / "out")
    assert not (tmp_path / "out" / "sam_encoder.onnx").exists()
