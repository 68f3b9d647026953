"""Built-in plugin module 'models': real CLIP, DINO and SAM models (weights supplied by the user).

Components: feature_extractor ``open-clip``, ``clip-onnx``, ``dino-torch``, ``dino-onnx``;
segmenter ``sam-torch``, ``sam-onnx``. Each sits behind an install extra (clip, dino, sam, onnx)
and imports its runtime only in its factory. Model files are looked up in ``$GAUTOAO_MODELS``
(default ``~/.cache/gautoao/models``) unless an option gives a path; ``gautoao export-onnx``
writes the ONNX files from the torch models.
"""

from gautoao_core.hookspec import hookimpl
from gautoao_core.registry import ComponentSpec

from . import clip, dino, sam


@hookimpl
def gautoao_components():
    return [
        ComponentSpec(kind="feature_extractor", name="open-clip", options=clip.OpenClipOptions,
                      factory=clip.make_open_clip, check=clip.check_open_clip,
                      summary="OpenCLIP (torch) per-mask and text embeddings; extra: clip"),
        ComponentSpec(kind="feature_extractor", name="clip-onnx", options=clip.ClipOnnxOptions,
                      factory=clip.OnnxClipExtractor, check=clip.check_clip_onnx,
                      summary="CLIP image + text encoder ONNX files with the CLIP BPE tokenizer; extra: onnx"),
        ComponentSpec(kind="feature_extractor", name="dino-torch", options=dino.DinoTorchOptions,
                      factory=dino.make_dino_torch, check=dino.check_dino_torch,
                      summary="DINO / DINOv2 ViT from timm, dense patch features; extra: dino"),
        ComponentSpec(kind="feature_extractor", name="dino-onnx", options=dino.DinoOnnxOptions,
                      factory=dino.OnnxDinoExtractor, check=dino.check_dino_onnx,
                      summary="DINO ViT ONNX file, dense patch features; extra: onnx"),
        ComponentSpec(kind="segmenter", name="sam-torch", options=sam.SamTorchOptions,
                      factory=sam.make_sam_torch, check=sam.check_sam_torch,
                      summary="Segment Anything (torch), three-level automatic masks or prompted; extra: sam"),
        ComponentSpec(kind="segmenter", name="sam-onnx", options=sam.SamOnnxOptions,
                      factory=sam.OnnxSamSegmenter, check=sam.check_sam_onnx,
                      summary="Segment Anything encoder + decoder ONNX files, three-level automatic masks; extra: onnx"),
    ]
