"""``hf-dino``: DINOv2 / DINOv3 dense patch features through Hugging Face transformers.

Loads ``Dinov2Model``, ``Dinov2WithRegistersModel`` or ``DINOv3ViTModel`` checkpoints. The image is
resized and normalised as in :mod:`.dino` (longer side about ``input_long_side``, both sides
multiples of the patch size; mean/std of the checkpoint's ``preprocessor_config.json``, else
ImageNet's); ``last_hidden_state`` is [class token, register tokens, patch tokens] and
``dense(image) -> float32 (h, w, dim)`` keeps the patch tokens on their grid.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar, Literal

import numpy as np

from gautoao_core.types import ImageInput

from . import HfDinoOptions, hf
from . import _common as C
from .dino import IMAGENET_MEAN, IMAGENET_STD, _DinoExtractor, dino_input, grid_size, tokens_to_grid

PLUGIN = "hf-dino"
KINDS = {"dinov2": "Dinov2Model", "dinov2_with_registers": "Dinov2WithRegistersModel", "dinov3_vit": "DINOv3ViTModel"}


def prefix_tokens(config: Any) -> int:
    """Class token + register tokens ahead of the patch tokens in last_hidden_state."""
    return 1 + int(getattr(config, "num_register_tokens", 0) or 0)


class HfDinoExtractor(_DinoExtractor):
    """A transformers DINO ViT; built by :func:`make_hf_dino`."""

    family: ClassVar[Literal["clip", "dino"]] = "dino"

    def __init__(self, model: Any, input_long_side: int = 448, device: str = "cpu",
                 mean: Sequence[float] = IMAGENET_MEAN, std: Sequence[float] = IMAGENET_STD, identity: str = "") -> None:
        import torch

        self._torch = torch
        self.model = model
        cfg = model.config
        ps = cfg.patch_size
        self.patch = int(ps[0] if isinstance(ps, (tuple, list)) else ps)
        self.num_prefix = prefix_tokens(cfg)
        self.long_side, self.device = input_long_side, device
        self.mean, self.std = tuple(mean), tuple(std)
        self.dtype = next(model.parameters()).dtype
        self._dim = int(cfg.hidden_size)
        self._identity = identity or f"HfDinoExtractor:{type(model).__name__}"

    def input_for(self, rgb: np.ndarray) -> np.ndarray:
        """float32 (1, 3, H', W') model input of an image."""
        return dino_input(rgb, grid_size(*rgb.shape[:2], self.long_side, self.patch), self.mean, self.std)

    def dense(self, image: ImageInput) -> np.ndarray:
        x = self.input_for(C.image_rgb(image))
        with self._torch.inference_mode():
            tokens = self.model(pixel_values=hf.to_tensor(x, self.device, self.dtype)).last_hidden_state
        return tokens_to_grid(tokens.float().cpu().numpy(), self.num_prefix, x.shape[2] // self.patch, x.shape[3] // self.patch)

    def identity(self) -> str:
        return self._identity


def make_hf_dino(opt: HfDinoOptions) -> HfDinoExtractor:
    model, folder, device = hf.load_model(PLUGIN, opt, KINDS)
    pre = hf.preprocessor_config(folder)
    return HfDinoExtractor(model, opt.input_long_side, device, pre.get("image_mean", IMAGENET_MEAN),
                           pre.get("image_std", IMAGENET_STD), hf.identity(PLUGIN, opt, folder))


def check_hf_dino(opt: HfDinoOptions | None = None) -> str | None:
    return hf.check(PLUGIN, opt, KINDS)
