"""``hf-sam``: Segment Anything through Hugging Face transformers (``SamModel``).

The image embedding is computed once per frame (``get_image_embeddings``, cached for the last
image); the mask decoder is then prompted by the point grid of the three-level automatic mask
generator in :mod:`gautoao_core.masks` (``amg.points_per_batch`` prompts per decoder call), or by
the given points / box. Pre- and post-processing are those of :mod:`.sam` (resize the longer side
to the encoder size, pixel mean/std, zero padding; logits upsampled, cropped and resized back),
which are also what transformers' SamProcessor does. On the CPU the image encoder's attention runs
through :mod:`.sam_attention` (option ``attention``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gautoao_core.masks import AmgOptions

from . import HfSamOptions, hf
from .sam import SAM_PIXEL_MEAN, SAM_PIXEL_STD, _SamSegmenter, sam_input, upscale_logits
from .sam_attention import use_blocked_attention

PLUGIN = "hf-sam"
KINDS = {"sam": "SamModel"}


class HfSamSegmenter(_SamSegmenter):
    """A transformers ``SamModel``; built by :func:`make_hf_sam`."""

    def __init__(self, model: Any, amg: AmgOptions | None = None, device: str = "cpu",
                 mean=SAM_PIXEL_MEAN, std=SAM_PIXEL_STD, identity: str = "") -> None:
        import torch

        super().__init__()
        self._torch = torch
        self.model = model
        self.device = device
        self.dtype = next(model.parameters()).dtype
        self.img_size = int(model.config.vision_config.image_size)
        self.mean, self.std = tuple(mean), tuple(std)
        self.amg = amg or AmgOptions()
        self._identity = identity or f"HfSamSegmenter:{type(model).__name__}"

    def _embed(self, rgb: np.ndarray) -> Any:
        x = hf.to_tensor(sam_input(rgb, self.img_size, self.mean, self.std), self.device, self.dtype)
        with self._torch.inference_mode():
            return self.model.get_image_embeddings(x)

    def _decode(self, emb, coords, labels, box, hw):
        torch = self._torch
        b = coords.shape[0]
        points = point_labels = boxes = None
        if coords.shape[1] > 0:  # transformers' layout: (image batch 1, prompt batch B, points N, 2)
            points = hf.to_tensor(coords[None], self.device, self.dtype)
            point_labels = torch.from_numpy(labels[None]).to(self.device, torch.long)
        if box is not None:
            boxes = hf.to_tensor(np.repeat(box[None, None], b, 1), self.device, self.dtype)
        with torch.inference_mode():
            out = self.model(image_embeddings=emb, input_points=points, input_labels=point_labels,
                             input_boxes=boxes, multimask_output=True)
        return upscale_logits(out.pred_masks[0], self.img_size, hw), out.iou_scores[0].float().cpu().numpy()

    def identity(self) -> str:
        return self._identity


def make_hf_sam(opt: HfSamOptions) -> HfSamSegmenter:
    model, folder, device = hf.load_model(PLUGIN, opt, KINDS)
    if opt.attention == "blocked" or (opt.attention == "auto" and device == "cpu"):
        use_blocked_attention(model)
    pre = hf.preprocessor_config(folder)
    # the processor stores mean/std on the 0-1 scale; SAM's pixel statistics are on 0-255
    mean = [255.0 * v for v in pre["image_mean"]] if "image_mean" in pre else SAM_PIXEL_MEAN
    std = [255.0 * v for v in pre["image_std"]] if "image_std" in pre else SAM_PIXEL_STD
    return HfSamSegmenter(model, opt.amg, device, mean, std, hf.identity(PLUGIN, opt, folder))


def check_hf_sam(opt: HfSamOptions | None = None) -> str | None:
    return hf.check(PLUGIN, opt, KINDS)
