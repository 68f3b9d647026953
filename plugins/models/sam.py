"""SAM segmenters: ``sam-torch`` (segment-anything) and ``sam-onnx`` (image encoder + mask decoder ONNX).

Without prompts, :meth:`segment` runs the point-grid automatic mask generation of
:mod:`gautoao_core.masks` (three multimask outputs -> subpart / part / whole, then per-level
de-duplication). With prompts (points and/or a box in image pixels) it returns the three
multimask outputs of that one prompt, one mask per level, scored stability x predicted IoU.

Conventions shared by both runtimes (those of segment-anything): the image is resized so its
longer side is the encoder size S (1024), normalised with SAM's pixel mean/std on the 0-255
scale and zero-padded at the bottom/right to S x S; prompt coordinates are scaled by the same
factor; the decoder's low-resolution logits are upsampled to S, cropped to the resized image and
resized to the original. A mask is ``logits > 0``.

ONNX files: the encoder takes float32 (1, 3, S, S) (preprocessed as above) or, as exported with
segment-anything's ``use_preprocess``, the resized float32 (h, w, 3) image on the 0-255 scale,
and outputs ``image_embeddings``; the decoder has segment-anything's ONNX signature
(image_embeddings, point_coords, point_labels, mask_input, has_mask_input, orig_im_size ->
masks, iou_predictions, low_res_masks), exported without single-mask selection (3 multimask
outputs, or 4 with the single-mask output first, which is dropped). A decoder whose batch
dimension is fixed to 1 is run one prompt at a time.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from gautoao_core.errors import PluginError, ShapeError
from gautoao_core.interfaces import Segmenter
from gautoao_core.masks import AmgOptions, generate_masks, stability_scores
from gautoao_core.types import LEVELS, ImageInput, LevelMasks, MaskSet, Prompts

from . import SamOnnxOptions, SamTorchOptions
from . import _common as C

SAM_PIXEL_MEAN = (123.675, 116.28, 103.53)
SAM_PIXEL_STD = (58.395, 57.12, 57.375)
#: Default checkpoint file names of the released SAM models, by model type.
SAM_CHECKPOINTS = {"vit_h": "sam_vit_h_4b8939.pth", "vit_l": "sam_vit_l_0b3195.pth", "vit_b": "sam_vit_b_01ec64.pth"}
HOW_SAM = "Download it from the segment-anything release page (model checkpoints section)."
HOW_ONNX = "Create both files with `gautoao export-onnx sam --model-type vit_h --checkpoint sam_vit_h_4b8939.pth --out DIR`."


def resized_shape(height: int, width: int, long_side: int) -> tuple[int, int]:
    """segment-anything's resize: longer side -> long_side, rounding half up."""
    scale = long_side / max(height, width)
    return int(height * scale + 0.5), int(width * scale + 0.5)


def sam_input(rgb: np.ndarray, size: int, mean=SAM_PIXEL_MEAN, std=SAM_PIXEL_STD, pad: bool = True) -> np.ndarray:
    """float32 (1, 3, size, size) resized, normalised, zero-padded; or (h, w, 3) 0-255 if not pad."""
    import cv2

    h, w = resized_shape(*rgb.shape[:2], size)
    interp = cv2.INTER_AREA if h < rgb.shape[0] else cv2.INTER_LINEAR
    x = cv2.resize(rgb, (w, h), interpolation=interp).astype(np.float32)
    if not pad:
        return x
    x = (x - np.asarray(mean, np.float32)) / np.asarray(std, np.float32)
    out = np.zeros((1, 3, size, size), np.float32)
    out[0, :, :h, :w] = x.transpose(2, 0, 1)
    return out


def upscale_logits(low: Any, img_size: int, hw: tuple[int, int]) -> np.ndarray:
    """Decoder logits torch (B, 3, h, w) -> float32 (B, 3, H, W): upsampled to S, cropped, resized to hw."""
    import torch
    import torch.nn.functional as F

    nh, nw = resized_shape(*hw, img_size)
    with torch.no_grad():
        up = F.interpolate(low.float(), (img_size, img_size), mode="bilinear", align_corners=False)
        up = F.interpolate(up[..., :nh, :nw], hw, mode="bilinear", align_corners=False)
    return up.cpu().numpy()


def _prompt_arrays(prompts: Prompts, height: int, width: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(points float32 (P,2), labels float32 (P,), box float32 (4,) or None), checked, in pixels."""
    pts = np.zeros((0, 2), np.float32) if prompts.points is None else np.asarray(prompts.points, np.float32).reshape(-1, 2)
    if prompts.point_labels is None:
        labels = np.ones(len(pts), np.float32)
    else:
        labels = np.asarray(prompts.point_labels, np.float32).reshape(-1)
        if labels.shape != (len(pts),):
            raise ShapeError(f"Prompts.point_labels: expected ({len(pts)},), got {labels.shape}")
        if not np.isin(labels, (0, 1)).all():
            raise ShapeError("Prompts.point_labels: use 1 (foreground) or 0 (background)")
    box = None if prompts.box is None else np.asarray(prompts.box, np.float32).reshape(4)
    if box is not None and not (box[2] > box[0] and box[3] > box[1]):
        raise ShapeError(f"Prompts.box: expected (x0, y0, x1, y1) with x1 > x0 and y1 > y0, got {box.tolist()}")
    if len(pts) == 0 and box is None:
        raise ShapeError("Prompts: give at least one point or a box (or no Prompts for automatic masks)")
    return pts, labels, box


class _SamSegmenter(Segmenter):
    """Runtime-independent part: embedding cache, prompted and automatic segmentation.

    Subclasses give ``img_size`` and implement ``_embed(rgb) -> embedding`` and
    ``_decode(embedding, coords float32 (B,N,2) resized frame, labels float32 (B,N), box float32
    (4,) resized frame or None, (H, W)) -> (logits float32 (B,3,H,W), iou float32 (B,3))``.
    """

    img_size: int = 1024
    amg: AmgOptions

    def __init__(self) -> None:
        self._cache_key: bytes | None = None
        self._cache_emb: Any = None

    def _embed(self, rgb: np.ndarray) -> Any:
        raise NotImplementedError

    def _decode(self, emb: Any, coords: np.ndarray, labels: np.ndarray, box: np.ndarray | None,
                hw: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def embedding(self, rgb: np.ndarray) -> Any:
        """The image embedding, cached for the last image (prompted calls on one frame reuse it)."""
        key = hashlib.blake2b(rgb.tobytes(), digest_size=16).digest() + bytes(str(rgb.shape), "ascii")
        if key != self._cache_key:
            self._cache_emb, self._cache_key = self._embed(rgb), key
        return self._cache_emb

    def prompt_scale(self, height: int, width: int) -> np.ndarray:
        """float32 (2,) x and y factors from image pixels to the encoder input's pixels: SAM resizes
        the longer side to ``img_size`` (one factor for both)."""
        return np.full(2, self.img_size / max(height, width), np.float32)

    def mask_decoder(self, rgb: np.ndarray) -> Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """The :data:`gautoao_core.masks.MaskDecoder` of this image: one foreground point per prompt."""
        emb = self.embedding(rgb)
        h, w = rgb.shape[:2]
        scale = self.prompt_scale(h, w)

        def decode(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            coords = (np.asarray(points, np.float32) * scale)[:, None, :]
            return self._decode(emb, coords, np.ones(coords.shape[:2], np.float32), None, (h, w))

        return decode

    def segment(self, image: ImageInput, prompts: Prompts | None = None) -> MaskSet:
        rgb = C.image_rgb(image)
        h, w = rgb.shape[:2]
        if prompts is None or (prompts.points is None and prompts.box is None):
            return generate_masks(self.mask_decoder(rgb), h, w, self.amg)
        pts, labels, box = _prompt_arrays(prompts, h, w)
        scale = self.prompt_scale(h, w)
        logits, iou = self._decode(self.embedding(rgb), (pts * scale)[None], labels[None],
                                   None if box is None else box * np.tile(scale, 2), (h, w))
        stab = stability_scores(logits, self.amg.mask_threshold, self.amg.stability_offset)
        score = np.clip(stab * iou, 0.0, 1.0).astype(np.float32)
        masks = logits > self.amg.mask_threshold
        levels = {lv: LevelMasks(masks=masks[:, k], scores=score[:, k]) for k, lv in enumerate(LEVELS)}
        return MaskSet(levels=levels).validate(h, w)


class TorchSamSegmenter(_SamSegmenter):
    """SAM through a segment-anything ``Sam`` module (or a module with the same parts).

    Used parts: ``image_encoder`` (with ``img_size``), ``prompt_encoder(points=, boxes=, masks=)``
    and ``get_dense_pe()``, ``mask_decoder(image_embeddings=, image_pe=, sparse_prompt_embeddings=,
    dense_prompt_embeddings=, multimask_output=True)``, ``pixel_mean``/``pixel_std`` (3,1,1).
    """

    def __init__(self, sam: Any, amg: AmgOptions | None = None, device: str = "cpu", identity: str = "") -> None:
        import torch

        super().__init__()
        self._torch = torch
        self.sam = sam.to(device).eval()
        self.device = device
        self.img_size = int(sam.image_encoder.img_size)
        self.amg = amg or AmgOptions()
        self._identity = identity or f"TorchSamSegmenter:{type(sam).__name__}"

    def _embed(self, rgb: np.ndarray) -> Any:
        torch = self._torch
        mean = self.sam.pixel_mean.detach().cpu().numpy().reshape(3)
        std = self.sam.pixel_std.detach().cpu().numpy().reshape(3)
        x = torch.from_numpy(sam_input(rgb, self.img_size, mean, std)).to(self.device)
        with torch.no_grad():
            return self.sam.image_encoder(x)

    def _decode(self, emb, coords, labels, box, hw):
        torch = self._torch
        b = coords.shape[0]
        boxes = None if box is None else torch.from_numpy(np.repeat(box[None], b, 0)).to(self.device)
        points = None
        if coords.shape[1] > 0:
            points = (torch.from_numpy(coords).to(self.device), torch.from_numpy(labels).to(self.device))
        with torch.no_grad():
            sparse, dense = self.sam.prompt_encoder(points=points, boxes=boxes, masks=None)
            low, iou = self.sam.mask_decoder(image_embeddings=emb, image_pe=self.sam.prompt_encoder.get_dense_pe(),
                                             sparse_prompt_embeddings=sparse, dense_prompt_embeddings=dense,
                                             multimask_output=True)
        return upscale_logits(low, self.img_size, hw), iou.float().cpu().numpy()

    def identity(self) -> str:
        return self._identity


class OnnxSamSegmenter(_SamSegmenter):
    """SAM through an encoder and a decoder ONNX file (see the module docstring for their layout)."""

    def __init__(self, options: SamOnnxOptions) -> None:
        super().__init__()
        self.options = options
        self.amg = options.amg
        self.encoder_path = C.resolve_model_path(options.encoder, "sam_encoder.onnx")
        self.decoder_path = C.resolve_model_path(options.decoder, "sam_decoder.onnx")
        self.enc = C.onnx_session(self.encoder_path, "SAM image encoder", options.providers)
        self.dec = C.onnx_session(self.decoder_path, "SAM mask decoder", options.providers)
        enc_in = self.enc.get_inputs()[0]
        self._enc_name = enc_in.name
        if len(enc_in.shape) == 4 and isinstance(enc_in.shape[2], int):
            self._enc_pad, self.img_size = True, int(enc_in.shape[2])
            if options.encoder_size not in (None, self.img_size):
                raise PluginError(f"encoder_size {options.encoder_size} differs from the encoder's fixed input size {self.img_size}; leave it unset")
        elif len(enc_in.shape) == 3:
            self._enc_pad, self.img_size = False, options.encoder_size or 1024
        else:
            raise PluginError(f"SAM encoder '{self.encoder_path}': expected input (1, 3, S, S) or (h, w, 3), got {enc_in.shape}")
        names = {i.name: i for i in self.dec.get_inputs()}
        want = ("image_embeddings", "point_coords", "point_labels", "mask_input", "has_mask_input", "orig_im_size")
        missing = [n for n in want if n not in names]
        if missing:
            raise PluginError(f"SAM decoder '{self.decoder_path}' lacks inputs {missing}; it needs segment-anything's ONNX signature {list(want)}")
        self._batch1 = names["point_coords"].shape[0] == 1
        mshape = names["mask_input"].shape
        self._mask_hw = tuple(s if isinstance(s, int) else None for s in mshape[2:])
        outs = [o.name for o in self.dec.get_outputs()]
        self._out = [outs.index("masks") if "masks" in outs else 0, outs.index("iou_predictions") if "iou_predictions" in outs else 1]

    def _embed(self, rgb: np.ndarray) -> Any:
        x = sam_input(rgb, self.img_size, pad=self._enc_pad)
        emb = np.asarray(self.enc.run(None, {self._enc_name: x})[0], np.float32)
        if emb.ndim != 4 or emb.shape[0] != 1:
            raise ShapeError(f"SAM encoder output: expected (1, C, h, w), got {emb.shape}")
        return emb

    def _decode(self, emb, coords, labels, box, hw):
        b = coords.shape[0]
        if box is not None:  # a box is two extra points labelled 2 and 3
            coords = np.concatenate([coords, np.repeat(box.reshape(1, 2, 2), b, 0)], axis=1)
            labels = np.concatenate([labels, np.repeat(np.array([[2, 3]], np.float32), b, 0)], axis=1)
        else:  # no box: SAM's padding point, label -1
            coords = np.concatenate([coords, np.zeros((b, 1, 2), np.float32)], axis=1)
            labels = np.concatenate([labels, -np.ones((b, 1), np.float32)], axis=1)
        mh, mw = (s or 4 * e for s, e in zip(self._mask_hw, emb.shape[2:], strict=True))
        feed = {"image_embeddings": emb, "mask_input": np.zeros((1, 1, mh, mw), np.float32),
                "has_mask_input": np.zeros((1,), np.float32), "orig_im_size": np.array(hw, np.float32)}
        step = 1 if self._batch1 else b
        ms, ious = [], []
        for s in range(0, b, step):
            feed["point_coords"] = np.ascontiguousarray(coords[s:s + step], np.float32)
            feed["point_labels"] = np.ascontiguousarray(labels[s:s + step], np.float32)
            res = self.dec.run(None, feed)
            ms.append(np.asarray(res[self._out[0]], np.float32))
            ious.append(np.asarray(res[self._out[1]], np.float32))
        masks, iou = np.concatenate(ms), np.concatenate(ious)
        if masks.shape[1] == 4:  # exported with all four mask tokens: the first is the single-mask output
            masks, iou = masks[:, 1:], iou[:, 1:]
        if masks.shape[1:] != (3, *hw) or iou.shape != (b, 3):
            raise ShapeError(f"SAM decoder output: expected masks (B, 3, {hw[0]}, {hw[1]}) and iou (B, 3), got "
                             f"{masks.shape} and {iou.shape}; export it without single-mask selection")
        return masks, iou

    def identity(self) -> str:
        return C.identity_string("sam-onnx", self.options, {"encoder": self.encoder_path, "decoder": self.decoder_path})


def sam_checkpoint_path(opt: SamTorchOptions) -> Path:
    default = SAM_CHECKPOINTS.get(opt.model_type, f"sam_{opt.model_type}.pth")
    return C.resolve_model_path(opt.checkpoint, default)


def make_sam_torch(opt: SamTorchOptions) -> TorchSamSegmenter:
    what = "segmenter 'sam-torch'"
    sa = C.import_module("segment_anything", "segment-anything", "sam", what)
    if opt.model_type not in sa.sam_model_registry:
        raise PluginError(f"unknown SAM model_type '{opt.model_type}'; valid: {', '.join(sorted(sa.sam_model_registry))}")
    path = C.require_file(sam_checkpoint_path(opt), f"SAM {opt.model_type} checkpoint", HOW_SAM)
    device = C.torch_device(opt.device)
    state = C.load_weights(path, f"SAM {opt.model_type} checkpoint", "sam")  # tensors only, whatever torch.load defaults to
    sam = sa.sam_model_registry[opt.model_type](checkpoint=None)
    try:
        sam.load_state_dict(state)
    except (RuntimeError, KeyError, ValueError) as exc:
        raise PluginError(f"SAM checkpoint '{path}' does not fit model_type {opt.model_type}: "
                          f"{' '.join(str(exc).split())[:300]}") from None
    return TorchSamSegmenter(sam, opt.amg, device, C.identity_string("sam-torch", opt, {"checkpoint": path}))


def check_sam_torch(opt: SamTorchOptions | None = None) -> str | None:
    opt = opt or SamTorchOptions()
    return (C.torchvision_reason("segment_anything", "segment-anything", "sam", "hf-sam")
            or C.file_reason(sam_checkpoint_path(opt), f"SAM {opt.model_type} checkpoint", HOW_SAM))


def check_sam_onnx(opt: SamOnnxOptions | None = None) -> str | None:
    opt = opt or SamOnnxOptions()
    return (C.module_reason("onnxruntime", "onnxruntime", "onnx")
            or C.file_reason(C.resolve_model_path(opt.encoder, "sam_encoder.onnx"), "SAM image encoder ONNX file", HOW_ONNX)
            or C.file_reason(C.resolve_model_path(opt.decoder, "sam_decoder.onnx"), "SAM mask decoder ONNX file", HOW_ONNX))
