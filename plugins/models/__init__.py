"""Built-in plugin module 'models': real CLIP, DINO and SAM models (weights supplied by the user).

Components: feature_extractor ``hf-clip``, ``open-clip``, ``clip-onnx``, ``hf-dino``,
``dino-torch``, ``dino-onnx``; segmenter ``hf-sam``, ``sam-torch``, ``sam-onnx``. Each sits behind an
install extra (hf, clip, dino, sam, onnx) and imports its runtime only in its factory. The hf-*
plugins (Hugging Face transformers) need no torchvision; open-clip, dino-torch and sam-torch do. Model files are looked up in ``$GAUTOAO_MODELS``
(default ``~/.cache/gautoao/models``) unless an option gives a path; ``gautoao export-onnx``
writes the ONNX files from the torch or hf models. The hf-* plugins take hub ids or folders (their
``model`` option) and read the local Hugging Face cache, offline unless ``allow_download`` is set.
"""

from gautoao_core.hookspec import hookimpl
from gautoao_core.registry import ComponentSpec

from . import clip, dino, hf_clip, hf_dino, hf_sam, sam


@hookimpl
def gautoao_components():
    return [
        ComponentSpec(kind="feature_extractor", name="hf-clip", options=hf_clip.HfClipOptions,
                      factory=hf_clip.make_hf_clip, check=hf_clip.check_hf_clip,
                      summary="CLIP / SigLIP through transformers, per-mask and text embeddings; extra: hf"),
        ComponentSpec(kind="feature_extractor", name="hf-dino", options=hf_dino.HfDinoOptions,
                      factory=hf_dino.make_hf_dino, check=hf_dino.check_hf_dino,
                      summary="DINOv2 / DINOv3 through transformers, dense patch features; extra: hf"),
        ComponentSpec(kind="segmenter", name="hf-sam", options=hf_sam.HfSamOptions,
                      factory=hf_sam.make_hf_sam, check=hf_sam.check_hf_sam,
                      summary="Segment Anything through transformers, three-level automatic masks or prompted; extra: hf"),
        ComponentSpec(kind="feature_extractor", name="open-clip", options=clip.OpenClipOptions,
                      factory=clip.make_open_clip, check=clip.check_open_clip,
                      summary="OpenCLIP (torch; needs torchvision) per-mask and text embeddings; extra: clip"),
        ComponentSpec(kind="feature_extractor", name="clip-onnx", options=clip.ClipOnnxOptions,
                      factory=clip.OnnxClipExtractor, check=clip.check_clip_onnx,
                      summary="CLIP image + text encoder ONNX files with the CLIP BPE tokenizer; extra: onnx"),
        ComponentSpec(kind="feature_extractor", name="dino-torch", options=dino.DinoTorchOptions,
                      factory=dino.make_dino_torch, check=dino.check_dino_torch,
                      summary="DINO / DINOv2 ViT from timm (needs torchvision), dense patch features; extra: dino"),
        ComponentSpec(kind="feature_extractor", name="dino-onnx", options=dino.DinoOnnxOptions,
                      factory=dino.OnnxDinoExtractor, check=dino.check_dino_onnx,
                      summary="DINO ViT ONNX file, dense patch features; extra: onnx"),
        ComponentSpec(kind="segmenter", name="sam-torch", options=sam.SamTorchOptions,
                      factory=sam.make_sam_torch, check=sam.check_sam_torch,
                      summary="Segment Anything (torch; needs torchvision), three-level automatic masks or prompted; extra: sam"),
        ComponentSpec(kind="segmenter", name="sam-onnx", options=sam.SamOnnxOptions,
                      factory=sam.OnnxSamSegmenter, check=sam.check_sam_onnx,
                      summary="Segment Anything encoder + decoder ONNX files, three-level automatic masks; extra: onnx"),
    ]
