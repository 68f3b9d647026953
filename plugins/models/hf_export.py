"""ONNX files from the hf-* plugins' checkpoints, in the layouts clip-onnx, dino-onnx and sam-onnx read.

Each function loads the checkpoint through its plugin (so the same folder or hub id, the same
offline default) and hands the transformers model, wrapped in the call names the exporters of
:mod:`.export` use, to those exporters:

* ``hf-clip`` -> clip_image.onnx, clip_text.onnx (text length fixed to the text tower's) and the
  BPE merges file of the checkpoint's tokenizer (``bpe_simple_vocab_16e6.txt.gz``), checked to give
  the same token ids as the tokenizer; only CLIP checkpoints (SigLIP's tokenizer is not CLIP's BPE).
* ``hf-dino`` -> dino.onnx at a fixed input size, with the patch-size metadata.
* ``hf-sam`` -> sam_encoder.onnx and sam_decoder.onnx with segment-anything's ONNX decoder
  signature, built from transformers' SamModel parts (see :func:`hf_sam_decoder_module`).
"""

from __future__ import annotations

import gzip
import json
from pathlib import Path
from typing import Any

from gautoao_core.errors import ConfigError, PluginError

from . import BPE_FILE, export

SAMPLE_TEXTS = ["a photo of a mug", "the stem of a sunflower", "handle"]


def _module(torch: Any, methods: dict[str, Any]) -> Any:
    """A torch module whose named methods call the given functions (the names export.py traces)."""
    mod = torch.nn.Module()
    for name, fn in methods.items():
        setattr(mod, name, fn)
    return mod


def bpe_merges(tokenizer: Any) -> list[tuple[str, str]]:
    """The ranked BPE merges of a transformers (tokenizers-backed) CLIP tokenizer."""
    model = json.loads(tokenizer.backend_tokenizer.to_str())["model"]
    if model.get("type") != "BPE":
        raise PluginError(f"the checkpoint's tokenizer is a {model.get('type')} model, not CLIP's BPE; clip-onnx cannot read it")
    return [tuple(m.split(" ")) if isinstance(m, str) else tuple(m) for m in model["merges"]]


def write_bpe(tokenizer: Any, path: Path, context_length: int) -> Path:
    """Write the merges file clip-onnx's tokenizer reads; refuse it unless its ids equal the checkpoint's."""
    import numpy as np

    from .clip_tokenizer import ClipTokenizer

    merges = bpe_merges(tokenizer)
    with gzip.open(path, "wt", encoding="utf-8") as f:
        f.write("#version: written by gautoao export-onnx hf-clip\n" + "\n".join(f"{a} {b}" for a, b in merges) + "\n")
    ours = ClipTokenizer(path, max_merges=len(merges), context_length=context_length)
    theirs = tokenizer(SAMPLE_TEXTS, padding="max_length", max_length=context_length, truncation=True)["input_ids"]
    for row, want in zip(ours(SAMPLE_TEXTS), theirs, strict=True):
        n = int(np.flatnonzero(row == ours.eot_id)[0]) + 1
        if list(row[:n]) != list(want[:n]):
            path.unlink()
            raise PluginError("the checkpoint's tokenizer does not give CLIP's BPE token ids; clip-onnx cannot use it")
    return path


def export_hf_clip(opt: Any, out: Path) -> dict[str, Path]:
    import torch

    from .hf_clip import make_hf_clip, pooled

    ext = make_hf_clip(opt.model_copy(update={"device": "cpu", "dtype": "fp32"}))
    if ext.model.config.model_type != "clip":
        raise PluginError(f"export-onnx hf-clip: '{opt.model}' is a {ext.model.config.model_type} checkpoint; "
                          "clip-onnx reads CLIP checkpoints only (its tokenizer is CLIP's BPE)")
    m = ext.model
    wrapper = _module(torch, {"encode_image": lambda x: pooled(m.get_image_features(pixel_values=x)),
                              "encode_text": lambda ids: pooled(m.get_text_features(input_ids=ids))})
    wrapper.add_module("m", m)
    paths = export.export_clip(wrapper, out, image_size=ext.image_size, context_length=ext.context_length)
    paths["vocab"] = write_bpe(ext.tokenizer, Path(out) / BPE_FILE, ext.context_length)
    return paths


def export_hf_dino(opt: Any, out: Path, size_hw: tuple[int, int] | None = None) -> dict[str, Path]:
    import torch

    from .dino import grid_size
    from .hf_dino import make_hf_dino

    ext = make_hf_dino(opt.model_copy(update={"device": "cpu", "dtype": "fp32"}))
    size = tuple(size_hw) if size_hw else grid_size(480, 640, opt.input_long_side, ext.patch)
    if size[0] % ext.patch or size[1] % ext.patch:
        raise ConfigError(f"--size {size[0]} {size[1]} must be multiples of the model's patch size {ext.patch}")
    m = ext.model
    wrapper = _module(torch, {"forward_features": lambda x: m(pixel_values=x).last_hidden_state})
    wrapper.add_module("m", m)
    return {"dino": export.export_dino(wrapper, Path(out) / "dino.onnx", size, ext.patch, ext.num_prefix)}


def hf_sam_decoder_module(model: Any) -> Any:
    """transformers' SamModel prompt encoder + mask decoder behind segment-anything's ONNX decoder signature.

    The prompt encoding is SamPromptEncoder's, with the label switch written out so that any mix
    traces: -1 padding (not_a_point_embed, no position), 0/1 background/foreground points, 2/3 box
    corners (point_embed[k] added to the positional encoding of the pixel centre); the dense mask
    embedding is switched by has_mask_input.
    """
    import torch

    class Decoder(torch.nn.Module):
        def __init__(self, m):
            super().__init__()
            self.m = m
            self.img_size = int(m.config.vision_config.image_size)

        def forward(self, image_embeddings, point_coords, point_labels, mask_input, has_mask_input, orig_im_size):
            pe = self.m.prompt_encoder
            s = pe.input_image_size
            emb = pe.shared_embedding((point_coords + 0.5)[None], (s, s))  # (1, B, N, C)
            lab = point_labels[None].unsqueeze(-1)
            emb = emb * (lab != -1).to(emb.dtype) + pe.not_a_point_embed.weight * (lab == -1).to(emb.dtype)
            for k, point_embed in enumerate(pe.point_embed):
                emb = emb + point_embed.weight * (lab == k).to(emb.dtype)
            has = has_mask_input.reshape(-1, 1, 1, 1)
            dense = has * pe.mask_embed(mask_input) + (1 - has) * pe.no_mask_embed.weight.reshape(1, -1, 1, 1)
            masks, iou = self.m.mask_decoder(
                image_embeddings=image_embeddings, image_positional_embeddings=self.m.get_image_wide_positional_embeddings(),
                sparse_prompt_embeddings=emb, dense_prompt_embeddings=dense, multimask_output=True)
            masks, iou = masks[0], iou[0]  # image batch 1: (B, 3, h, w), (B, 3)
            return export.upscale_traced(masks, orig_im_size, self.img_size), iou, masks

    return Decoder(model)


def export_hf_sam(opt: Any, out: Path) -> dict[str, Path]:
    import torch

    from .hf_sam import HfSam2Segmenter, make_hf_sam

    # transformers' attention: the exported graph is its plain one, which ONNX Runtime optimises itself
    seg = make_hf_sam(opt.model_copy(update={"device": "cpu", "dtype": "fp32", "attention": "transformers"}))
    if isinstance(seg, HfSam2Segmenter):
        raise PluginError(f"export-onnx hf-sam: '{opt.model}' is a SAM 2 checkpoint; sam-onnx reads SAM's encoder and "
                          "decoder signature, so only SAM (SamModel) checkpoints export; run SAM 2 through hf-sam")
    m = seg.model
    encoder = _module(torch, {"forward": lambda image: m.get_image_embeddings(image)})
    encoder.add_module("m", m)
    return export.export_sam_parts(encoder, hf_sam_decoder_module(m), seg.img_size, Path(out))


def export_checkpoint(plugin: str, model: str, out: Path, allow_download: bool = False,
                      size_hw: tuple[int, int] | None = None) -> dict[str, Path]:
    """``gautoao export-onnx hf-clip|hf-dino|hf-sam``: the checkpoint of ``plugin`` -> its ONNX files in ``out``."""
    from .hf_clip import HfClipOptions
    from .hf_dino import HfDinoOptions
    from .hf_sam import HfSamOptions

    out.mkdir(parents=True, exist_ok=True)
    if plugin == "hf-clip":
        return export_hf_clip(HfClipOptions(model=model, allow_download=allow_download), out)
    if plugin == "hf-dino":
        return export_hf_dino(HfDinoOptions(model=model, allow_download=allow_download), out, size_hw)
    if plugin == "hf-sam":
        return export_hf_sam(HfSamOptions(model=model, allow_download=allow_download), out)
    raise ConfigError(f"unknown hf plugin '{plugin}'; use hf-clip, hf-dino or hf-sam")


__all__ = ["export_checkpoint", "export_hf_clip", "export_hf_dino", "export_hf_sam", "hf_sam_decoder_module",
           "write_bpe", "bpe_merges"]
