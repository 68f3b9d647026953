"""DINO dense features: ``dino-torch`` (timm ViT, DINO or DINOv2) and ``dino-onnx``.

``dense(image) -> float32 (h, w, dim)``: the ViT's patch tokens (class and register tokens
dropped) on the patch grid of the resized image; callers upsample to the image size. The image
is resized so that its longer side is about ``input_long_side`` with both sides multiples of the
patch size, then normalised with the ImageNet mean and std (what DINO and DINOv2 were trained with).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np

from gautoao_core.errors import PluginError, ShapeError
from gautoao_core.interfaces import FeatureExtractor
from gautoao_core.types import ImageInput

from . import META_PATCH, DinoOnnxOptions, DinoTorchOptions
from . import _common as C

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
HOW_TIMM = "Any timm checkpoint matching model_name works (e.g. the .bin/.safetensors of the timm hub model)."
HOW_ONNX = "Create it with `gautoao export-onnx dino --model vit_small_patch14_dinov2.lvd142m --out DIR`."


def grid_size(height: int, width: int, long_side: int, patch: int) -> tuple[int, int]:
    """(H', W'): the resized size, longer side ~long_side, both positive multiples of ``patch``."""
    scale = long_side / max(height, width)
    return (max(1, round(height * scale / patch)) * patch, max(1, round(width * scale / patch)) * patch)


def dino_input(rgb: np.ndarray, size_hw: tuple[int, int], mean: Sequence[float] = IMAGENET_MEAN,
               std: Sequence[float] = IMAGENET_STD) -> np.ndarray:
    """float32 (1, 3, H', W'): rgb uint8 (H, W, 3) resized to size_hw and normalised."""
    import cv2

    h, w = size_hw
    interp = cv2.INTER_AREA if h < rgb.shape[0] else cv2.INTER_LINEAR
    x = cv2.resize(rgb, (w, h), interpolation=interp).astype(np.float32) / 255.0
    x = (x - np.asarray(mean, np.float32)) / np.asarray(std, np.float32)
    return np.ascontiguousarray(x.transpose(2, 0, 1)[None])


def tokens_to_grid(tokens: np.ndarray, num_prefix: int, gh: int, gw: int) -> np.ndarray:
    """(1, num_prefix + gh*gw, dim) tokens -> float32 (gh, gw, dim) patch features."""
    if tokens.ndim != 3 or tokens.shape[1] != num_prefix + gh * gw:
        raise ShapeError(f"ViT tokens: expected (1, {num_prefix}+{gh}*{gw}, dim), got {tokens.shape}; "
                         "is this a ViT (timm convnets have no patch tokens)?")
    return np.ascontiguousarray(tokens[0, num_prefix:].reshape(gh, gw, -1), dtype=np.float32)


class _DinoExtractor(FeatureExtractor):
    """What both DINO runtimes share: ``dim`` from the model metadata, else from one patch-sized run."""

    _dim: int | None
    patch: int

    @property
    def dim(self) -> int:
        if self._dim is None:
            self._dim = int(self.dense(np.zeros((self.patch, self.patch, 3), np.uint8)).shape[-1])
        return self._dim


class TorchDinoExtractor(_DinoExtractor):
    """Dense ViT patch features from a torch model with ``forward_features(x) -> (B, prefix+N, dim)``."""

    family: ClassVar[Literal["clip", "dino"]] = "dino"

    def __init__(self, model: Any, patch_size: int, num_prefix_tokens: int, input_long_side: int = 448,
                 device: str = "cpu", mean: Sequence[float] = IMAGENET_MEAN, std: Sequence[float] = IMAGENET_STD,
                 identity: str = "") -> None:
        import torch

        self._torch = torch
        self.model = model.to(device).eval()
        self.patch = int(patch_size)
        self.num_prefix = int(num_prefix_tokens)
        self.long_side = input_long_side
        self.device = device
        self.mean, self.std = mean, std
        self._identity = identity or f"TorchDinoExtractor:{type(model).__name__}"
        self._dim = int(getattr(model, "num_features", 0) or getattr(model, "embed_dim", 0)) or None

    def dense(self, image: ImageInput) -> np.ndarray:
        rgb = C.image_rgb(image)
        size = grid_size(*rgb.shape[:2], self.long_side, self.patch)
        x = self._torch.from_numpy(dino_input(rgb, size, self.mean, self.std)).to(self.device)
        with self._torch.no_grad():
            tokens = self.model.forward_features(x).float().cpu().numpy()
        return tokens_to_grid(tokens, self.num_prefix, size[0] // self.patch, size[1] // self.patch)

    def identity(self) -> str:
        return self._identity


class OnnxDinoExtractor(_DinoExtractor):
    """Dense patch features from an ONNX file written by ``gautoao export-onnx dino``."""

    family: ClassVar[Literal["clip", "dino"]] = "dino"

    def __init__(self, options: DinoOnnxOptions) -> None:
        self.options = options
        self.path = C.resolve_model_path(options.model, "dino.onnx")
        self.sess = C.onnx_session(self.path, "DINO", options.providers)
        inp = self.sess.get_inputs()[0]
        if len(inp.shape) != 4:
            raise PluginError(f"DINO ONNX '{self.path}': expected input (1, 3, H, W), got {inp.shape}")
        self._name = inp.name
        self._static = (inp.shape[2], inp.shape[3]) if all(isinstance(s, int) for s in inp.shape[2:]) else None
        meta = self.sess.get_modelmeta().custom_metadata_map
        patch = options.patch_size or (int(meta[META_PATCH]) if META_PATCH in meta else None)
        if patch is None:
            raise PluginError(f"DINO ONNX '{self.path}' has no '{META_PATCH}' metadata; set the patch_size option")
        self.patch = patch
        out = self.sess.get_outputs()[0].shape
        self._dim = out[-1] if isinstance(out[-1], int) else None

    def dense(self, image: ImageInput) -> np.ndarray:
        rgb = C.image_rgb(image)
        size = self._static or grid_size(*rgb.shape[:2], self.options.input_long_side, self.patch)
        out = np.asarray(self.sess.run(None, {self._name: dino_input(rgb, size)})[0])
        gh, gw = size[0] // self.patch, size[1] // self.patch
        if out.shape[:3] != (1, gh, gw):
            raise ShapeError(f"DINO ONNX output: expected (1, {gh}, {gw}, dim), got {out.shape}")
        return np.ascontiguousarray(out[0], dtype=np.float32)

    def identity(self) -> str:
        return C.identity_string("dino-onnx", self.options, {"model": self.path})


def timm_patch_info(model: Any) -> tuple[int, int]:
    """(patch_size, num_prefix_tokens) of a timm ViT."""
    ps = getattr(getattr(model, "patch_embed", None), "patch_size", None)
    if ps is None:
        raise PluginError(f"{type(model).__name__} is not a ViT with patch_embed.patch_size; choose a ViT model_name")
    patch = int(ps[0] if isinstance(ps, (tuple, list)) else ps)
    return patch, int(getattr(model, "num_prefix_tokens", 1))


def make_dino_torch(opt: DinoTorchOptions) -> TorchDinoExtractor:
    timm = C.import_module("timm", "timm", "dino", "feature_extractor 'dino-torch'")
    device = C.torch_device(opt.device)
    files: dict[str, Path] = {}
    kwargs: dict[str, Any] = {"pretrained": opt.pretrained and not opt.checkpoint, "num_classes": 0}
    state = None
    if opt.checkpoint:  # loaded here, not by timm: its loader unpickles with weights_only=False
        path = C.require_file(C.resolve_model_path(opt.checkpoint, opt.checkpoint), "DINO checkpoint", HOW_TIMM)
        state, files = C.load_weights(path, "DINO checkpoint", "dino"), {"checkpoint": path}
    try:  # ViTs accept any input size with dynamic_img_size (timm >= 0.9)
        model = timm.create_model(opt.model_name, dynamic_img_size=True, **kwargs)
    except TypeError:
        model = timm.create_model(opt.model_name, **kwargs)
    if state is not None:
        _load_state(model, state, "DINO checkpoint")
    patch, prefix = timm_patch_info(model)
    ident = C.identity_string("dino-torch", opt, files, timm=getattr(timm, "__version__", "?"))
    return TorchDinoExtractor(model, patch, prefix, opt.input_long_side, device, identity=ident)


def _load_state(model: Any, state: dict[str, Any], what: str) -> None:
    try:
        model.load_state_dict(state)
    except (RuntimeError, KeyError, ValueError) as exc:
        raise PluginError(f"{what} does not fit model_name: {' '.join(str(exc).split())[:300]}") from None


def check_dino_torch(opt: DinoTorchOptions | None = None) -> str | None:
    opt = opt or DinoTorchOptions()
    reason = C.torchvision_reason("timm", "timm", "dino", "hf-dino")
    if reason is None and opt.checkpoint:
        reason = C.file_reason(C.resolve_model_path(opt.checkpoint, opt.checkpoint), "DINO checkpoint", HOW_TIMM)
    return reason


def check_dino_onnx(opt: DinoOnnxOptions | None = None) -> str | None:
    opt = opt or DinoOnnxOptions()
    return (C.module_reason("onnxruntime", "onnxruntime", "onnx")
            or C.file_reason(C.resolve_model_path(opt.model, "dino.onnx"), "DINO ONNX file", HOW_ONNX))
