"""Torch -> ONNX conversion of the CLIP, DINO and SAM models (used by ``gautoao export-onnx``).

Each function takes the torch model object, so the same code exports the real models (loaded by
the command) and the tiny test models. The legacy TorchScript exporter is used (``dynamo=False``):
it needs no extra package and handles these graphs.

Written layouts (what the ONNX plugins read):

* CLIP: ``clip_image.onnx`` pixel_values float32 (B, 3, S, S) -> image_embeds (B, dim);
  ``clip_text.onnx`` input_ids int64 (B, L) -> text_embeds (B, dim); B dynamic.
* DINO: ``dino.onnx`` pixel_values float32 (1, 3, H, W) -> patch_features (1, H/p, W/p, dim), H and W
  fixed at export; metadata ``gautoao.patch_size``.
* SAM: ``sam_encoder.onnx`` image float32 (1, 3, S, S) preprocessed -> image_embeddings;
  ``sam_decoder.onnx`` with segment-anything's ONNX signature, batch and point count dynamic,
  the three multimask outputs only.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

from . import _common as C

OPSET = 17


def _torch():
    return C.import_module("torch", "torch", "onnx", "ONNX export")


def _export(module: Any, args: tuple, path: Path, inputs: list[str], outputs: list[str],
            dynamic: dict[str, dict[int, str]] | None = None) -> Path:
    torch = _torch()
    C.import_module("onnx", "onnx", "onnx", "ONNX export")
    path.parent.mkdir(parents=True, exist_ok=True)
    module.eval()
    with warnings.catch_warnings():  # the legacy exporter warns about its own deprecation and tracing
        warnings.simplefilter("ignore")
        with torch.no_grad():
            torch.onnx.export(module, args, str(path), input_names=inputs, output_names=outputs,
                              dynamic_axes=dynamic or {}, opset_version=OPSET, dynamo=False)
    return path


def add_metadata(path: Path, values: dict[str, str]) -> None:
    import onnx

    model = onnx.load(str(path))
    for k, v in values.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = k, str(v)
    onnx.save(model, str(path))


def export_clip(model: Any, out_dir: Path, image_size: int = 224, context_length: int = 77) -> dict[str, Path]:
    """Write clip_image.onnx and clip_text.onnx for a model with ``encode_image``/``encode_text``."""
    torch = _torch()

    class Image(torch.nn.Module):
        def __init__(self, m):
            super().__init__()
            self.m = m

        def forward(self, x):
            return self.m.encode_image(x)

    class Text(torch.nn.Module):
        def __init__(self, m):
            super().__init__()
            self.m = m

        def forward(self, ids):
            return self.m.encode_text(ids)

    out_dir = Path(out_dir)
    image = _export(Image(model), (torch.zeros(2, 3, image_size, image_size),), out_dir / "clip_image.onnx",
                    ["pixel_values"], ["image_embeds"], {"pixel_values": {0: "batch"}, "image_embeds": {0: "batch"}})
    ids = torch.zeros(2, context_length, dtype=torch.long)
    ids[:, 0], ids[:, 1] = 1, 2  # any ids; the argmax picks the "end" position while tracing
    text = _export(Text(model), (ids,), out_dir / "clip_text.onnx",
                   ["input_ids"], ["text_embeds"], {"input_ids": {0: "batch"}, "text_embeds": {0: "batch"}})
    return {"image": image, "text": text}


def export_dino(model: Any, path: Path, size_hw: tuple[int, int], patch_size: int, num_prefix_tokens: int) -> Path:
    """Write a DINO ONNX file for input size size_hw (multiples of patch_size)."""
    torch = _torch()
    h, w = size_hw
    if h % patch_size or w % patch_size:
        raise ValueError(f"export size {h}x{w} must be a multiple of the patch size {patch_size}")
    gh, gw = h // patch_size, w // patch_size

    class Dense(torch.nn.Module):
        def __init__(self, m):
            super().__init__()
            self.m = m

        def forward(self, x):
            tokens = self.m.forward_features(x)
            return tokens[:, num_prefix_tokens:].reshape(1, gh, gw, tokens.shape[-1])

    path = _export(Dense(model), (torch.zeros(1, 3, h, w),), Path(path), ["pixel_values"], ["patch_features"])
    from . import META_PATCH

    add_metadata(path, {META_PATCH: str(patch_size)})
    return path


def sam_decoder_module(sam: Any):
    """A torch module with segment-anything's ONNX decoder signature, multimask outputs only.

    Uses the parts of segment-anything's ``Sam`` the way its own prompt encoder does, rewritten
    without data-dependent control flow so that it traces: point embeddings chosen by label
    (-1 padding, 0 background, 1 foreground, 2/3 box corners), the dense mask embedding switched
    by ``has_mask_input``, the decoder's logits upsampled to S, cropped and resized to orig_im_size.
    """
    torch = _torch()

    class Decoder(torch.nn.Module):
        def __init__(self, sam):
            super().__init__()
            self.sam = sam
            self.img_size = int(sam.image_encoder.img_size)

        def forward(self, image_embeddings, point_coords, point_labels, mask_input, has_mask_input, orig_im_size):
            pe = self.sam.prompt_encoder
            # +0.5: pixel centres, as segment-anything's prompt encoder does
            emb = pe.pe_layer._pe_encoding((point_coords + 0.5) / self.img_size)
            lab = point_labels.unsqueeze(-1)
            emb = emb * (lab != -1).to(emb.dtype) + pe.not_a_point_embed.weight * (lab == -1).to(emb.dtype)
            for k in range(pe.num_point_embeddings):
                emb = emb + pe.point_embeddings[k].weight * (lab == k).to(emb.dtype)
            has = has_mask_input.reshape(-1, 1, 1, 1)
            dense = has * pe.mask_downscaling(mask_input) + (1 - has) * pe.no_mask_embed.weight.reshape(1, -1, 1, 1)
            masks, iou = self.sam.mask_decoder.predict_masks(
                image_embeddings=image_embeddings, image_pe=pe.get_dense_pe(),
                sparse_prompt_embeddings=emb, dense_prompt_embeddings=dense)
            masks, iou = masks[:, 1:], iou[:, 1:]  # drop the single-mask token: keep the three multimask outputs
            return upscale_traced(masks, orig_im_size, self.img_size), iou, masks

    return Decoder(sam)


def upscale_traced(masks: Any, orig_im_size: Any, img_size: int) -> Any:
    """(B, 3, h, w) low-res logits -> (B, 3, H, W) at orig_im_size, written so that it traces (ONNX)."""
    torch = _torch()
    import torch.nn.functional as F

    size = orig_im_size.to(torch.float32)
    scale = img_size / torch.max(size)
    pre = torch.floor(size * scale + 0.5).to(torch.int64)
    up = F.interpolate(masks, size=(img_size, img_size), mode="bilinear", align_corners=False)
    up = up[..., : pre[0], : pre[1]]
    hw = orig_im_size.to(torch.int64)
    return F.interpolate(up, size=(hw[0], hw[1]), mode="bilinear", align_corners=False)


def export_sam(sam: Any, out_dir: Path) -> dict[str, Path]:
    """Write sam_encoder.onnx and sam_decoder.onnx for a segment-anything ``Sam`` (or a module with its parts)."""
    torch = _torch()

    class Encoder(torch.nn.Module):
        def __init__(self, sam):
            super().__init__()
            self.enc = sam.image_encoder

        def forward(self, image):
            return self.enc(image)

    sam.eval()
    return export_sam_parts(Encoder(sam), sam_decoder_module(sam), int(sam.image_encoder.img_size), out_dir)


def export_sam_parts(encoder_module: Any, decoder_module: Any, s: int, out_dir: Path) -> dict[str, Path]:
    """Write sam_encoder.onnx (image (1, 3, s, s) -> image_embeddings) and sam_decoder.onnx
    (segment-anything's ONNX signature) from an encoder module and a decoder module of that signature."""
    torch = _torch()
    out_dir = Path(out_dir)
    encoder = _export(encoder_module, (torch.zeros(1, 3, s, s),), out_dir / "sam_encoder.onnx", ["image"], ["image_embeddings"])
    with torch.no_grad():
        emb = encoder_module(torch.zeros(1, 3, s, s))
    c, eh, ew = emb.shape[1:]
    args = (torch.randn(1, c, eh, ew), torch.randint(0, s, (1, 5, 2)).to(torch.float32),
            torch.tensor([[1, 0, 2, 3, -1]], dtype=torch.float32), torch.zeros(1, 1, 4 * eh, 4 * ew),
            torch.tensor([1.0]), torch.tensor([float(s) * 0.75, float(s)]))
    names = ["image_embeddings", "point_coords", "point_labels", "mask_input", "has_mask_input", "orig_im_size"]
    dynamic = {"point_coords": {0: "batch", 1: "num_points"}, "point_labels": {0: "batch", 1: "num_points"},
               "masks": {0: "batch", 2: "height", 3: "width"}, "iou_predictions": {0: "batch"},
               "low_res_masks": {0: "batch"}}
    decoder = _export(decoder_module, args, out_dir / "sam_decoder.onnx", names,
                      ["masks", "iou_predictions", "low_res_masks"], dynamic)
    return {"encoder": encoder, "decoder": decoder}


__all__ = ["export_clip", "export_dino", "export_sam", "export_sam_parts", "sam_decoder_module", "upscale_traced",
           "add_metadata"]
