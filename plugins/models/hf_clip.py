"""``hf-clip``: CLIP-family image and text towers through Hugging Face transformers.

Loads ``CLIPModel`` or ``SiglipModel`` checkpoints (both expose ``get_image_features`` and
``get_text_features`` into one embedding space). Masks are embedded with the project's crop recipe
(:mod:`.clip_preprocess`) at the checkpoint's input size, normalised with the mean/std of its
``preprocessor_config.json``; texts go through the checkpoint's own tokenizer, padded to the text
tower's length. Both are returned L2-normalised: ``embed_masks -> (M, dim)``, ``embed_text -> (T, dim)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar, Literal

import numpy as np

from . import HfClipOptions, hf
from . import _common as C
from .clip import _ClipExtractor
from .clip_preprocess import CLIP_MEAN, CLIP_STD

PLUGIN = "hf-clip"
KINDS = {"clip": "CLIPModel", "siglip": "SiglipModel"}
#: Normalisation when the checkpoint has no preprocessor_config.json.
DEFAULT_NORM = {"clip": (CLIP_MEAN, CLIP_STD), "siglip": ((0.5, 0.5, 0.5), (0.5, 0.5, 0.5))}


def pooled(out: Any) -> Any:
    """The embedding tensor of get_*_features: a tensor (transformers 4) or an output's pooler_output (5)."""
    return out if hasattr(out, "shape") else out.pooler_output


class HfClipExtractor(_ClipExtractor):
    """A transformers CLIP-family model with its tokenizer; built by :func:`make_hf_clip`."""

    family: ClassVar[Literal["clip", "dino"]] = "clip"

    def __init__(self, model: Any, tokenizer: Any, image_size: int, mean: Sequence[float] = CLIP_MEAN,
                 std: Sequence[float] = CLIP_STD, device: str = "cpu", batch_size: int = 64,
                 context_length: int = 77, identity: str = "") -> None:
        import torch

        self._torch = torch
        self.model = model
        self.tokenizer = tokenizer
        self.image_size = int(image_size)
        self.mean, self.std = tuple(mean), tuple(std)
        self.device, self.batch_size, self.context_length = device, batch_size, int(context_length)
        self.dtype = next(model.parameters()).dtype
        self._identity = identity or f"HfClipExtractor:{type(model).__name__}"
        self._dim: int | None = None

    def encode_images(self, batch: np.ndarray) -> np.ndarray:
        """float32 (B, 3, S, S) normalised crops -> float32 (B, dim), not normalised."""
        outs = []
        with self._torch.inference_mode():
            for s in range(0, len(batch), self.batch_size):
                x = hf.to_tensor(batch[s:s + self.batch_size], self.device, self.dtype)
                outs.append(pooled(self.model.get_image_features(pixel_values=x)).float().cpu().numpy())
        return np.concatenate(outs)

    def tokens(self, texts: Sequence[str]) -> dict[str, Any]:
        """The tokenizer's model inputs (input_ids, and attention_mask where it makes one), padded to the text length."""
        enc = self.tokenizer(list(texts), padding="max_length", max_length=self.context_length, truncation=True,
                             return_tensors="pt")
        return {k: v.to(self.device) for k, v in enc.items() if k in ("input_ids", "attention_mask")}

    def embed_text(self, texts: Sequence[str]) -> np.ndarray:
        with self._torch.inference_mode():
            out = pooled(self.model.get_text_features(**self.tokens(texts)))
        return C.l2_normalise(out.float().cpu().numpy())

    def identity(self) -> str:
        return self._identity


def make_hf_clip(opt: HfClipOptions) -> HfClipExtractor:
    model, folder, device = hf.load_model(PLUGIN, opt, KINDS)
    tf = C.import_module("transformers", "transformers", hf.EXTRA, PLUGIN)
    try:
        tokenizer = tf.AutoTokenizer.from_pretrained(str(folder), local_files_only=True)
    except (OSError, ValueError, TypeError) as exc:
        raise C.MissingModelFileError(f"{PLUGIN}: no usable tokenizer in '{folder}' ({exc}); the checkpoint needs "
                                      "its tokenizer files (tokenizer.json or vocab.json + merges.txt)") from exc
    cfg = model.config
    mean, std = DEFAULT_NORM[cfg.model_type]
    pre = hf.preprocessor_config(folder)
    mean, std = pre.get("image_mean", mean), pre.get("image_std", std)
    return HfClipExtractor(model, tokenizer, cfg.vision_config.image_size, mean, std, device, opt.batch_size,
                           cfg.text_config.max_position_embeddings, hf.identity(PLUGIN, opt, folder))


def check_hf_clip(opt: HfClipOptions | None = None) -> str | None:
    return hf.check(PLUGIN, opt, KINDS)
