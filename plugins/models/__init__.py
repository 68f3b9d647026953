"""Built-in plugin module 'models': real CLIP, DINO and SAM models (weights supplied by the user).

Components: feature_extractor ``hf-clip``, ``open-clip``, ``clip-onnx``, ``hf-dino``,
``dino-torch``, ``dino-onnx``; segmenter ``hf-sam``, ``sam-torch``, ``sam-onnx``. Each sits behind an
install extra (hf, clip, dino, sam, onnx) and imports its runtime only in its factory. The hf-*
plugins (Hugging Face transformers) need no torchvision; open-clip, dino-torch and sam-torch do. Model files are looked up in ``$GAUTOAO_MODELS``
(default ``~/.cache/gautoao/models``) unless an option gives a path; ``gautoao export-onnx``
writes the ONNX files from the torch or hf models. The hf-* plugins take hub ids or folders (their
``model`` option) and read the local Hugging Face cache, offline unless ``allow_download`` is set.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

# by module: a package attribute named `benchmark` would be replaced by the benchmark.py submodule on its import
from gautoao_core import contributions
from gautoao_core.hookspec import hookimpl
from gautoao_core.masks import AmgOptions
from gautoao_core.registry import ComponentSpec, PluginOptions, lazy, lazy_check


class HfOptions(PluginOptions):
    """Options every hf-* plugin has; ``model`` gets its default in each plugin."""

    model: str = Field(..., description="Hugging Face hub id (looked up in the local hub cache) or a local folder in the transformers layout")
    device: str = Field("auto", description="torch device: auto (cuda if available), cpu, cuda, cuda:1, ...")
    dtype: Literal["fp32", "fp16", "bf16"] = Field("fp32", description="weights and activations: fp32, fp16 or bf16 (fp16/bf16 mainly for GPUs)")
    allow_download: bool = Field(False, description="fetch a hub id that is not in the local cache (default false: offline, local_files_only)")


BPE_FILE = "bpe_simple_vocab_16e6.txt.gz"


class OpenClipOptions(PluginOptions):
    model_name: str = Field("ViT-B-16", description="OpenCLIP architecture name (LangSplat: ViT-B-16)")
    pretrained: str = Field("laion2b_s34b_b88k", description="OpenCLIP pretrained tag, fetched into OpenCLIP's cache on first use; ignored when checkpoint is set")
    checkpoint: str | None = Field(None, description="local checkpoint file instead of the pretrained tag (a bare name is looked up in $GAUTOAO_MODELS)")
    device: str = Field("auto", description="torch device: auto (cuda if available), cpu, cuda, cuda:1, ...")
    batch_size: int = Field(64, ge=1, description="masks encoded per forward pass")


class ClipOnnxOptions(PluginOptions):
    image_encoder: str = Field("clip_image.onnx", description="image encoder ONNX file: input float32 (B, 3, S, S) normalised, output (B, dim); a bare name is looked up in $GAUTOAO_MODELS")
    text_encoder: str = Field("clip_text.onnx", description="text encoder ONNX file: input int64 (B, context_length) token ids, output (B, dim)")
    bpe_vocab: str | None = Field(None, description=f"CLIP BPE merges file; default: the one OpenCLIP ships if installed, else $GAUTOAO_MODELS/{BPE_FILE}")
    image_size: int | None = Field(None, ge=16, description="input size S; default: the model's static input size, else 224")
    context_length: int | None = Field(None, ge=2, description="text length; default: the model's static input length, else 77")
    batch_size: int = Field(32, ge=1, description="masks encoded per run (a model with a fixed batch size uses its own)")
    providers: list[str] = Field(default_factory=lambda: ["CPUExecutionProvider"], description="onnxruntime execution providers, in order of preference")


#: ONNX metadata key the exporter writes: the ViT patch size.
META_PATCH = "gautoao.patch_size"


class DinoTorchOptions(PluginOptions):
    model_name: str = Field("vit_small_patch14_dinov2.lvd142m", description="timm ViT name, e.g. vit_small_patch14_dinov2.lvd142m (DINOv2) or vit_base_patch8_224.dino (DINO, as LERF-TOGO)")
    pretrained: bool = Field(True, description="fetch timm's pretrained weights into its cache on first use; ignored when checkpoint is set")
    checkpoint: str | None = Field(None, description="local timm checkpoint file (a bare name is looked up in $GAUTOAO_MODELS)")
    input_long_side: int = Field(448, ge=16, description="the image is resized so its longer side is about this many pixels (multiples of the patch size)")
    device: str = Field("auto", description="torch device: auto (cuda if available), cpu, cuda, ...")


class DinoOnnxOptions(PluginOptions):
    model: str = Field("dino.onnx", description="ONNX file: input float32 (1, 3, H, W) normalised, output (1, H/p, W/p, dim); a bare name is looked up in $GAUTOAO_MODELS")
    input_long_side: int = Field(448, ge=16, description="resize target of the longer side when the model's input size is not fixed")
    patch_size: int | None = Field(None, ge=1, description=f"ViT patch size; default: the '{META_PATCH}' metadata the exporter writes")
    providers: list[str] = Field(default_factory=lambda: ["CPUExecutionProvider"], description="onnxruntime execution providers, in order of preference")


class SamTorchOptions(PluginOptions):
    model_type: str = Field("vit_h", description="segment-anything registry key: vit_h (LangSplat), vit_l or vit_b")
    checkpoint: str | None = Field(None, description="checkpoint file; default $GAUTOAO_MODELS/<the released file name of model_type>, e.g. sam_vit_h_4b8939.pth")
    device: str = Field("auto", description="torch device: auto (cuda if available), cpu, cuda, ...")
    amg: AmgOptions = Field(default_factory=AmgOptions, description="automatic mask generation (used when no prompts are given)")


class SamOnnxOptions(PluginOptions):
    encoder: str = Field("sam_encoder.onnx", description="image encoder ONNX file (a bare name is looked up in $GAUTOAO_MODELS)")
    decoder: str = Field("sam_decoder.onnx", description="mask decoder ONNX file with segment-anything's ONNX signature")
    encoder_size: int | None = Field(None, ge=16, description="encoder input size S; default: the encoder's fixed input size, else 1024 (SAM)")
    providers: list[str] = Field(default_factory=lambda: ["CPUExecutionProvider"], description="onnxruntime execution providers, in order of preference")
    amg: AmgOptions = Field(default_factory=AmgOptions, description="automatic mask generation (used when no prompts are given)")


class HfClipOptions(HfOptions):
    model: str = Field("openai/clip-vit-base-patch16", description="CLIP or SigLIP checkpoint: hub id or local folder (recommended: openai/clip-vit-base-patch16, or laion/CLIP-ViT-B-16-laion2B-s34B-b88K as LangSplat)")
    batch_size: int = Field(64, ge=1, description="mask crops encoded per forward pass")


class HfDinoOptions(HfOptions):
    model: str = Field("facebook/dinov2-small", description="DINOv2 / DINOv3 checkpoint: hub id or local folder (recommended: facebook/dinov2-small)")
    input_long_side: int = Field(448, ge=16, description="the image is resized so its longer side is about this many pixels (multiples of the patch size)")


class HfSamOptions(HfOptions):
    model: str = Field("facebook/sam-vit-base", description="SAM or SAM 2 checkpoint: hub id or local folder (recommended: facebook/sam-vit-base; facebook/sam-vit-huge is LangSplat's)")
    amg: AmgOptions = Field(default_factory=AmgOptions, description="automatic mask generation (used when no prompts are given); amg.points_per_batch is the decoder batch size")
    attention: Literal["auto", "blocked", "transformers"] = Field("auto", description="SAM image-encoder attention: blocked (position bias added per block of queries, faster on CPU), transformers (its own), auto (blocked on CPU, else transformers)")


@hookimpl
def gautoao_components():
    return [
        ComponentSpec(kind="feature_extractor", name="hf-clip", options=HfClipOptions,
                      factory=lazy("gautoao_plugins.models.hf_clip:make_hf_clip"), check=lazy_check("gautoao_plugins.models.hf_clip:check_hf_clip"),
                      summary="CLIP / SigLIP through transformers, per-mask and text embeddings; extra: hf"),
        ComponentSpec(kind="feature_extractor", name="hf-dino", options=HfDinoOptions,
                      factory=lazy("gautoao_plugins.models.hf_dino:make_hf_dino"), check=lazy_check("gautoao_plugins.models.hf_dino:check_hf_dino"),
                      summary="DINOv2 / DINOv3 through transformers, dense patch features; extra: hf"),
        ComponentSpec(kind="segmenter", name="hf-sam", options=HfSamOptions,
                      factory=lazy("gautoao_plugins.models.hf_sam:make_hf_sam"), check=lazy_check("gautoao_plugins.models.hf_sam:check_hf_sam"),
                      summary="Segment Anything through transformers, three-level automatic masks or prompted; extra: hf"),
        ComponentSpec(kind="feature_extractor", name="open-clip", options=OpenClipOptions,
                      factory=lazy("gautoao_plugins.models.clip:make_open_clip"), check=lazy_check("gautoao_plugins.models.clip:check_open_clip"),
                      summary="OpenCLIP (torch; needs torchvision) per-mask and text embeddings; extra: clip"),
        ComponentSpec(kind="feature_extractor", name="clip-onnx", options=ClipOnnxOptions,
                      factory=lazy("gautoao_plugins.models.clip:OnnxClipExtractor"), check=lazy_check("gautoao_plugins.models.clip:check_clip_onnx"),
                      summary="CLIP image + text encoder ONNX files with the CLIP BPE tokenizer; extra: onnx"),
        ComponentSpec(kind="feature_extractor", name="dino-torch", options=DinoTorchOptions,
                      factory=lazy("gautoao_plugins.models.dino:make_dino_torch"), check=lazy_check("gautoao_plugins.models.dino:check_dino_torch"),
                      summary="DINO / DINOv2 ViT from timm (needs torchvision), dense patch features; extra: dino"),
        ComponentSpec(kind="feature_extractor", name="dino-onnx", options=DinoOnnxOptions,
                      factory=lazy("gautoao_plugins.models.dino:OnnxDinoExtractor"), check=lazy_check("gautoao_plugins.models.dino:check_dino_onnx"),
                      summary="DINO ViT ONNX file, dense patch features; extra: onnx"),
        ComponentSpec(kind="segmenter", name="sam-torch", options=SamTorchOptions,
                      factory=lazy("gautoao_plugins.models.sam:make_sam_torch"), check=lazy_check("gautoao_plugins.models.sam:check_sam_torch"),
                      summary="Segment Anything (torch; needs torchvision), three-level automatic masks or prompted; extra: sam"),
        ComponentSpec(kind="segmenter", name="sam-onnx", options=SamOnnxOptions,
                      factory=lazy("gautoao_plugins.models.sam:OnnxSamSegmenter"), check=lazy_check("gautoao_plugins.models.sam:check_sam_onnx"),
                      summary="Segment Anything encoder + decoder ONNX files, three-level automatic masks; extra: onnx"),
    ]


@hookimpl
def gautoao_commands():
    from .export_commands import commands

    return [*commands(), contributions.benchmark("models", "per-frame CLIP, DINO and SAM time of the hf-* plugins at the real "
                                   "models' sizes (random weights; extra hf)", "gautoao_plugins.models.benchmark:run",
                                   add_arguments="gautoao_plugins.models.benchmark:add_arguments")]
