"""``hf-sam``: Segment Anything through Hugging Face transformers (``SamModel``, and SAM 2's ``Sam2Model``).

The image embedding is computed once per frame (``get_image_embeddings``, cached for the last
image); the mask decoder is then prompted by the point grid of the three-level automatic mask
generator in :mod:`gautoao_core.masks` (``amg.points_per_batch`` prompts per decoder call), or by
the given points / box. Pre- and post-processing are those of :mod:`.sam` (resize the longer side
to the encoder size, pixel mean/std, zero padding; logits upsampled, cropped and resized back),
which are also what transformers' SamProcessor does. On the CPU the image encoder's attention runs
through :mod:`.sam_attention` (option ``attention``). SAM 2 checkpoints (:class:`HfSam2Segmenter`)
resize the image to the encoder's square (prompts scaled per axis), normalise on the 0-1 scale and
resize the decoder's logits straight back, as transformers' Sam2Processor does.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gautoao_core.masks import AmgOptions

from . import HfSamOptions, hf
from .sam import SAM_PIXEL_MEAN, SAM_PIXEL_STD, _SamSegmenter, sam_input, upscale_logits
from .sam_attention import apply_attention_option

PLUGIN = "hf-sam"
KINDS = {"sam": "SamModel", "sam2": "Sam2Model"}
#: SAM 2's pixel statistics when the checkpoint has no preprocessor_config.json (ImageNet's, 0-1 scale)
SAM2_MEAN, SAM2_STD = (0.485, 0.456, 0.406), (0.229, 0.224, 0.225)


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
        self.img_size = self._input_size(model)
        self.mean, self.std = tuple(mean), tuple(std)
        self.amg = amg or AmgOptions()
        self._identity = identity or f"{type(self).__name__}:{type(model).__name__}"

    @staticmethod
    def _input_size(model: Any) -> int:
        return int(model.config.vision_config.image_size)

    def _input(self, rgb: np.ndarray) -> np.ndarray:
        """float32 (1, 3, S, S): the encoder's input."""
        return sam_input(rgb, self.img_size, self.mean, self.std)

    def _logits(self, low: Any, hw: tuple[int, int]) -> np.ndarray:
        """Decoder logits torch (B, 3, h, w) -> float32 (B, 3, H, W) on the image."""
        return upscale_logits(low, self.img_size, hw)

    def _embed(self, rgb: np.ndarray) -> Any:
        x = hf.to_tensor(self._input(rgb), self.device, self.dtype)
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
        return self._logits(out.pred_masks[0], hw), out.iou_scores[0].float().cpu().numpy()

    def identity(self) -> str:
        return self._identity


def sam2_input(rgb: np.ndarray, size: int, mean=SAM2_MEAN, std=SAM2_STD) -> np.ndarray:
    """float32 (1, 3, size, size): SAM 2's input, the image resized to size x size (no padding),
    on the 0-1 scale, normalised."""
    import cv2

    interp = cv2.INTER_AREA if size < max(rgb.shape[:2]) else cv2.INTER_LINEAR
    x = cv2.resize(rgb, (size, size), interpolation=interp).astype(np.float32) / 255.0
    x = (x - np.asarray(mean, np.float32)) / np.asarray(std, np.float32)
    return np.ascontiguousarray(x.transpose(2, 0, 1)[None])


class HfSam2Segmenter(HfSamSegmenter):
    """A transformers ``Sam2Model`` (SAM 2, still images); built by :func:`make_hf_sam`.

    SAM 2 resizes the image to a square without keeping its aspect (so prompts scale per axis),
    its image embedding is a list of feature maps, and its low-resolution logits are resized
    straight to the image, as transformers' Sam2Processor does."""

    def __init__(self, model: Any, amg: AmgOptions | None = None, device: str = "cpu",
                 mean=SAM2_MEAN, std=SAM2_STD, identity: str = "") -> None:
        super().__init__(model, amg, device, mean, std, identity)

    @staticmethod
    def _input_size(model: Any) -> int:
        return int(model.config.prompt_encoder_config.image_size)

    def prompt_scale(self, height: int, width: int) -> np.ndarray:
        return np.array([self.img_size / width, self.img_size / height], np.float32)

    def _input(self, rgb: np.ndarray) -> np.ndarray:
        return sam2_input(rgb, self.img_size, self.mean, self.std)

    def _logits(self, low: Any, hw: tuple[int, int]) -> np.ndarray:
        import torch.nn.functional as F

        with self._torch.no_grad():
            return F.interpolate(low.float(), hw, mode="bilinear", align_corners=False).cpu().numpy()


def make_hf_sam(opt: HfSamOptions) -> HfSamSegmenter:
    model, folder, device = hf.load_model(PLUGIN, opt, KINDS)
    if hf.model_type(folder) == "sam2":
        pre = hf.preprocessor_config(folder)
        return HfSam2Segmenter(model, opt.amg, device, pre.get("image_mean", SAM2_MEAN), pre.get("image_std", SAM2_STD),
                               hf.identity(PLUGIN, opt, folder))
    apply_attention_option(model, opt.attention, device)
    pre = hf.preprocessor_config(folder)
    # the processor stores mean/std on the 0-1 scale; SAM's pixel statistics are on 0-255
    mean = [255.0 * v for v in pre["image_mean"]] if "image_mean" in pre else SAM_PIXEL_MEAN
    std = [255.0 * v for v in pre["image_std"]] if "image_std" in pre else SAM_PIXEL_STD
    return HfSamSegmenter(model, opt.amg, device, mean, std, hf.identity(PLUGIN, opt, folder))


def check_hf_sam(opt: HfSamOptions | None = None) -> str | None:
    return hf.check(PLUGIN, opt, KINDS)
