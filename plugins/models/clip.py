"""CLIP feature extractors: ``open-clip`` (torch, OpenCLIP) and ``clip-onnx`` (onnxruntime).

Both embed masks with the shared LangSplat recipe (:mod:`.clip_preprocess`) and return
L2-normalised float32 embeddings: ``embed_masks -> (M, dim)``, ``embed_text -> (T, dim)``.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np

from gautoao_core.errors import PluginError
from gautoao_core.interfaces import FeatureExtractor
from gautoao_core.types import ImageInput

from . import BPE_FILE, ClipOnnxOptions, OpenClipOptions
from . import _common as C
from .clip_preprocess import CLIP_MEAN, CLIP_STD, mask_batch

HOW_OPEN_CLIP = "Any OpenCLIP checkpoint (.pt/.bin/.safetensors) matching model_name works."
HOW_ONNX = "Create the files with `gautoao export-onnx clip --model ViT-B-16 --pretrained laion2b_s34b_b88k --out DIR`."


def _l2(x: np.ndarray) -> np.ndarray:
    return C.l2_normalise(x)


class _ClipExtractor(FeatureExtractor):
    """What the CLIP runtimes share: ``dim`` (metadata, else one text embedding) and ``embed_masks``
    (the crop recipe, then the runtime's ``encode_images`` on all crops, L2-normalised)."""

    family: ClassVar[Literal["clip", "dino"]] = "clip"
    _dim: int | None = None
    image_size: int
    mean: Sequence[float] = CLIP_MEAN
    std: Sequence[float] = CLIP_STD

    @property
    def dim(self) -> int:
        if self._dim is None:
            self._dim = int(self.embed_text([""]).shape[1])
        return self._dim

    def encode_images(self, batch: np.ndarray) -> np.ndarray:
        """float32 (B, 3, S, S) normalised crops -> float32 (B, dim), not yet normalised."""
        raise NotImplementedError

    def embed_masks(self, image: ImageInput, masks: np.ndarray) -> np.ndarray:
        rgb = C.image_rgb(image)
        masks = C.check_masks(masks, *rgb.shape[:2])
        if len(masks) == 0:
            return np.zeros((0, self.dim), np.float32)
        return _l2(self.encode_images(mask_batch(rgb, masks, self.image_size, self.mean, self.std)))


class TorchClipExtractor(_ClipExtractor):
    """CLIP through a torch model with ``encode_image(float (B,3,S,S))`` and ``encode_text(int64 (B,L))``.

    ``tokenizer(list[str]) -> (B, L)`` ids (numpy or torch). Built by the ``open-clip`` factory;
    tests inject a tiny model of the same architecture.
    """

    family: ClassVar[Literal["clip", "dino"]] = "clip"

    def __init__(self, model: Any, tokenizer: Callable[[list[str]], Any], image_size: int,
                 mean: Sequence[float] = CLIP_MEAN, std: Sequence[float] = CLIP_STD, device: str = "cpu",
                 batch_size: int = 64, identity: str = "") -> None:
        import torch

        self._torch = torch
        self.model = model.to(device).eval()
        self.tokenizer = tokenizer
        self.image_size = int(image_size)
        self.mean, self.std = tuple(mean), tuple(std)
        self.device = device
        self.batch_size = batch_size
        self._identity = identity or f"TorchClipExtractor:{type(model).__name__}"
        self._dim: int | None = None

    def encode_images(self, batch: np.ndarray) -> np.ndarray:
        torch = self._torch
        outs = []
        with torch.no_grad():
            for s in range(0, len(batch), self.batch_size):
                x = torch.from_numpy(batch[s:s + self.batch_size]).to(self.device)
                outs.append(self.model.encode_image(x).float().cpu().numpy())
        return np.concatenate(outs)

    def embed_text(self, texts: Sequence[str]) -> np.ndarray:
        torch = self._torch
        tokens = torch.as_tensor(np.asarray(self.tokenizer(list(texts))), dtype=torch.long).to(self.device)
        with torch.no_grad():
            out = self.model.encode_text(tokens).float().cpu().numpy()
        return _l2(out)

    def identity(self) -> str:
        return self._identity


class OnnxClipExtractor(_ClipExtractor):
    """CLIP through two ONNX files (image and text encoder) and :class:`ClipTokenizer`."""

    family: ClassVar[Literal["clip", "dino"]] = "clip"

    def __init__(self, options: ClipOnnxOptions) -> None:
        from .clip_tokenizer import ClipTokenizer

        self.options = options
        self.image_path = C.resolve_model_path(options.image_encoder, "clip_image.onnx")
        self.text_path = C.resolve_model_path(options.text_encoder, "clip_text.onnx")
        self.vocab_path = default_bpe_path(options.bpe_vocab)
        C.require_file(self.vocab_path, "CLIP BPE vocabulary", "It ships with OpenCLIP and OpenAI CLIP as bpe_simple_vocab_16e6.txt.gz.")
        self.image_sess = C.onnx_session(self.image_path, "CLIP image encoder", options.providers)
        self.text_sess = C.onnx_session(self.text_path, "CLIP text encoder", options.providers)
        img_in = self.image_sess.get_inputs()[0]
        txt_in = self.text_sess.get_inputs()[0]
        if len(img_in.shape) != 4 or len(txt_in.shape) != 2:
            raise PluginError(f"CLIP ONNX files have unexpected inputs: image {img_in.shape} (want B,3,S,S), text {txt_in.shape} (want B,L)")
        self._img_name, self._txt_name = img_in.name, txt_in.name
        static_s = img_in.shape[2] if isinstance(img_in.shape[2], int) else None
        self.image_size = options.image_size or static_s or 224
        if static_s is not None and self.image_size != static_s:
            raise PluginError(f"image_size {self.image_size} differs from the ONNX model's fixed input size {static_s}; leave image_size unset")
        static_l = txt_in.shape[1] if isinstance(txt_in.shape[1], int) else None
        ctx = options.context_length or static_l or 77
        self._img_batch = img_in.shape[0] if isinstance(img_in.shape[0], int) else None
        self._txt_batch = txt_in.shape[0] if isinstance(txt_in.shape[0], int) else None
        self.tokenizer = ClipTokenizer(self.vocab_path, context_length=ctx)
        dims = self.image_sess.get_outputs()[0].shape
        self._dim = dims[-1] if isinstance(dims[-1], int) else None

    def _run(self, sess, name: str, x: np.ndarray, fixed: int | None, chunk: int) -> np.ndarray:
        step = fixed or chunk
        outs = []
        for s in range(0, len(x), step):
            part = x[s:s + step]
            n = len(part)
            if fixed and n < fixed:  # a fixed-batch model: pad the last chunk, drop the padding after
                part = np.concatenate([part, np.repeat(part[-1:], fixed - n, axis=0)])
            outs.append(np.asarray(sess.run(None, {name: part})[0])[:n])
        return np.concatenate(outs)

    def encode_images(self, batch: np.ndarray) -> np.ndarray:
        return self._run(self.image_sess, self._img_name, batch, self._img_batch, self.options.batch_size)

    def embed_text(self, texts: Sequence[str]) -> np.ndarray:
        tokens = self.tokenizer(list(texts))
        return _l2(self._run(self.text_sess, self._txt_name, tokens, self._txt_batch, 64))

    def identity(self) -> str:
        return C.identity_string("clip-onnx", self.options, {"image": self.image_path, "text": self.text_path, "vocab": self.vocab_path})


def default_bpe_path(value: str | None) -> Path:
    """The BPE file: the option, else OpenCLIP's bundled copy when installed, else $GAUTOAO_MODELS/BPE_FILE."""
    if value:
        return C.resolve_model_path(value, BPE_FILE)
    try:
        spec = importlib.util.find_spec("open_clip")
    except (ImportError, ValueError):
        spec = None
    if spec is not None and spec.origin:
        bundled = Path(spec.origin).parent / BPE_FILE
        if bundled.is_file():
            return bundled
    return C.models_dir() / BPE_FILE




# ------------------------------------------------------------------------------------ factories --
def make_open_clip(opt: OpenClipOptions) -> TorchClipExtractor:
    what = "feature_extractor 'open-clip'"
    open_clip = C.import_module("open_clip", "open-clip-torch", "clip", what)
    device = C.torch_device(opt.device)
    pretrained: str = opt.pretrained
    files: dict[str, Path] = {}
    if opt.checkpoint:
        path = C.require_file(C.resolve_model_path(opt.checkpoint, opt.checkpoint), "OpenCLIP checkpoint", HOW_OPEN_CLIP)
        # OpenCLIP adapts a checkpoint to the model (position embeddings, old key layouts) as it
        # loads it; the file must first load as plain tensors, so its own loader unpickles nothing else
        C.load_weights(path, "OpenCLIP checkpoint", "clip")
        pretrained, files = str(path), {"checkpoint": path}
    model = open_clip.create_model_and_transforms(opt.model_name, pretrained=pretrained, device=device)[0]
    tokenizer = open_clip.get_tokenizer(opt.model_name)
    size = model.visual.image_size
    size = int(size[0] if isinstance(size, (tuple, list)) else size)
    mean = getattr(model.visual, "image_mean", None) or CLIP_MEAN
    std = getattr(model.visual, "image_std", None) or CLIP_STD
    ident = C.identity_string("open-clip", opt, files, open_clip=getattr(open_clip, "__version__", "?"))
    return TorchClipExtractor(model, tokenizer, size, mean, std, device, opt.batch_size, ident)


def check_open_clip(opt: OpenClipOptions | None = None) -> str | None:
    opt = opt or OpenClipOptions()
    reason = C.torchvision_reason("open_clip", "open-clip-torch", "clip", "hf-clip")
    if reason is None and opt.checkpoint:
        reason = C.file_reason(C.resolve_model_path(opt.checkpoint, opt.checkpoint), "OpenCLIP checkpoint", HOW_OPEN_CLIP)
    return reason


def check_clip_onnx(opt: ClipOnnxOptions | None = None) -> str | None:
    opt = opt or ClipOnnxOptions()
    reason = C.module_reason("onnxruntime", "onnxruntime", "onnx") or C.module_reason("regex", "regex", "onnx")
    for value, default, what in ((opt.image_encoder, "clip_image.onnx", "CLIP image encoder ONNX file"),
                                 (opt.text_encoder, "clip_text.onnx", "CLIP text encoder ONNX file")):
        reason = reason or C.file_reason(C.resolve_model_path(value, default), what, HOW_ONNX)
    return reason or C.file_reason(default_bpe_path(opt.bpe_vocab), "CLIP BPE vocabulary",
                                   "It ships with OpenCLIP and OpenAI CLIP as bpe_simple_vocab_16e6.txt.gz.")
