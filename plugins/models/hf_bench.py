"""Per-frame preprocessing cost of the hf-* plugins at the real architectures' sizes (``gautoao bench models``).

The models are built from transformers configs with the sizes of the recommended checkpoints and
random weights (the same layers, widths and input sizes, hence the same FLOPs): CLIP ViT-B/16
(224 px input), DINOv2-S/14 (640x480 resized to a long side of 448) and a SAM-family image encoder
at 1024 px, chosen from :data:`SAM_ARCHS`: SAM ViT-B (the quality choice) or one of the SlimSAM
checkpoints (SAM ViT-B pruned to a narrower width in the same ``SamModel`` layout; the speed
choice). One 640x480 frame is timed, stage by stage, the way the preprocess stage runs it:

* ``sam_embed``: the image embedding, once per frame;
* ``sam_prompted``: the mask decoder on the frame's one point prompt (the projected object
  centre), three masks, one per level; this is what the preprocess stage runs;
* ``sam_amg``: the alternative without a prompt, the automatic mask generator over a
  ``points_per_side``^2 grid with per-level de-duplication (LangSplat's way);
* ``clip_masks``: CLIP on ``n_masks`` mask crops (batched), standing for every kept mask of the three
  levels (random weights keep an arbitrary number of AMG masks, so the count is fixed here);
* ``dino``: dense DINO features.

Each stage reports wall seconds and the process's CPU seconds (``<stage>_cpu``); with torch's
threads on otherwise idle cores the wall time is about the CPU time divided by the thread count.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from gautoao_core.errors import ConfigError
from gautoao_core.logs import get_logger
from gautoao_core.masks import AmgOptions
from gautoao_core.types import ImageInput, Prompts

log = get_logger(__name__)

#: SAM image encoders ``gautoao bench models --sam`` builds: name -> (checkpoint whose size it has,
#: vision width, vision MLP width). All have SAM ViT-B's 12 layers, 12 heads, 16 px patches, 14 px
#: windows, global attention in layers 2, 5, 8, 11 and the same prompt encoder and mask decoder; the
#: SlimSAM checkpoints' config.json files change only the two widths.
SAM_ARCHS: dict[str, tuple[str, int, int]] = {
    "vit-b": ("facebook/sam-vit-base", 768, 3072),
    "slimsam-50": ("nielsr/slimsam-50-uniform", 384, 1536),
    "slimsam-77": ("nielsr/slimsam-77-uniform", 168, 696),
}

#: SAM 2 image encoders: name -> (checkpoint whose size it has, Hiera settings beyond transformers'
#: defaults, which are Hiera-T's). Hiera-T/S/B+ of the SAM 2 release: stages, channels, heads and the
#: blocks with global attention.
SAM2_ARCHS: dict[str, tuple[str, dict[str, Any]]] = {
    "sam2-tiny": ("facebook/sam2-hiera-tiny-hf", {}),
    "sam2-small": ("facebook/sam2-hiera-small-hf", dict(blocks_per_stage=[1, 2, 11, 2], global_attention_blocks=[7, 10, 13])),
    "sam2-base-plus": ("facebook/sam2-hiera-base-plus-hf", dict(
        hidden_size=112, num_attention_heads=2, blocks_per_stage=[2, 3, 16, 3], global_attention_blocks=[12, 16, 20],
        window_positional_embedding_background_size=[14, 14], embed_dim_per_stage=[112, 224, 448, 896],
        num_attention_heads_per_stage=[2, 4, 8, 16])),
}


def sam_checkpoint(sam: str) -> str:
    """The hub id whose sizes the encoder ``sam`` (a key of :data:`SAM_ARCHS` or :data:`SAM2_ARCHS`) has."""
    return SAM2_ARCHS[sam][0] if sam in SAM2_ARCHS else SAM_ARCHS[sam][0]


def sam2_config(quick: bool, hiera: dict[str, Any]) -> Any:
    """A SAM 2 config with the Hiera settings ``hiera``; a tiny 128 px one if ``quick``."""
    import transformers as tf

    if quick:  # a 128 px Hiera of 16-128 channels (a global block must not open a stage)
        hiera = dict(hidden_size=16, num_attention_heads=1, image_size=[128, 128], blocks_per_stage=[1, 2, 2, 1],
                     embed_dim_per_stage=[16, 32, 64, 128], num_attention_heads_per_stage=[1, 1, 2, 2],
                     window_size_per_stage=[8, 4, 4, 2], global_attention_blocks=[4],
                     window_positional_embedding_background_size=[2, 2])
    backbone = tf.Sam2HieraDetConfig(**hiera)
    size = backbone.image_size[0]
    vision = dict(backbone_config=backbone, backbone_channel_list=list(reversed(backbone.embed_dim_per_stage)))
    if quick:
        s = size // 4
        vision.update(backbone_feature_sizes=[[s, s], [s // 2, s // 2], [s // 4, s // 4]], fpn_hidden_size=32)
        return tf.Sam2Config(vision_config=tf.Sam2VisionConfig(**vision),
                             prompt_encoder_config=dict(hidden_size=32, image_size=size, patch_size=16),
                             mask_decoder_config=dict(hidden_size=32, num_attention_heads=2, mlp_dim=64, iou_head_hidden_dim=32))
    return tf.Sam2Config(vision_config=tf.Sam2VisionConfig(**vision))


def real_configs(quick: bool = False, sam: str = "vit-b") -> dict[str, Any]:
    """transformers configs of CLIP ViT-B/16, DINOv2-S/14 and the SAM encoder ``sam`` (a key of
    :data:`SAM_ARCHS`, or of :data:`SAM2_ARCHS` for a SAM 2 config); tiny ones if ``quick``."""
    import transformers as tf

    if sam not in SAM_ARCHS and sam not in SAM2_ARCHS:
        raise ConfigError(f"bench models: unknown SAM architecture '{sam}'; choose one of "
                          f"{sorted(SAM_ARCHS) + sorted(SAM2_ARCHS)}")

    if quick:
        vit = dict(hidden_size=32, intermediate_size=64, num_hidden_layers=2, num_attention_heads=2)
        return {"clip": tf.CLIPConfig(vision_config=dict(vit, image_size=32, patch_size=8), text_config=dict(vit), projection_dim=16),
                "dino": tf.Dinov2Config(**vit, patch_size=14),
                "sam": sam2_config(True, {}) if sam in SAM2_ARCHS else tf.SamConfig(
                    vision_config=dict(vit, image_size=128, patch_size=16, output_channels=32, window_size=4,
                                       global_attn_indexes=[1], num_pos_feats=16, mlp_dim=64),
                    prompt_encoder_config=dict(hidden_size=32, image_size=128, patch_size=16),
                    mask_decoder_config=dict(hidden_size=32, num_attention_heads=2, mlp_dim=64))}
    if sam in SAM2_ARCHS:
        sam_config = sam2_config(False, SAM2_ARCHS[sam][1])
    else:  # facebook/sam-vit-base, or a SlimSAM checkpoint (the same but for the two widths)
        _, width, mlp = SAM_ARCHS[sam]
        sam_config = tf.SamConfig(vision_config=dict(hidden_size=width, num_hidden_layers=12, num_attention_heads=12,
                                                     mlp_dim=mlp, global_attn_indexes=[2, 5, 8, 11], window_size=14,
                                                     image_size=1024, patch_size=16, output_channels=256))
    return {
        # openai/clip-vit-base-patch16 (text tower built too: it is part of the checkpoint, not timed)
        "clip": tf.CLIPConfig(vision_config=dict(hidden_size=768, intermediate_size=3072, num_hidden_layers=12,
                                                 num_attention_heads=12, image_size=224, patch_size=16),
                              text_config=dict(hidden_size=512, intermediate_size=2048, num_hidden_layers=12,
                                               num_attention_heads=8), projection_dim=512),
        # facebook/dinov2-small
        "dino": tf.Dinov2Config(hidden_size=384, num_hidden_layers=12, num_attention_heads=6, mlp_ratio=4,
                                patch_size=14, image_size=518),
        "sam": sam_config,
    }


def spread_weights(model: Any) -> Any:
    """Random weights of a realistic scale: normal with std 1/sqrt(fan-in) for every matrix and
    kernel (layer norms and biases as initialised). transformers' SAM initialiser uses std 1e-10,
    whose activations (about 1e-19) are nothing like a trained model's."""
    import torch

    with torch.no_grad():
        for name, param in model.named_parameters():
            if param.ndim > 1 and "layer_norm" not in name:
                param.normal_(0.0, 1.0 / param[0].numel() ** 0.5)
    return model


def build(quick: bool = False, device: str = "cpu", amg: AmgOptions | None = None, sam_arch: str = "vit-b",
          sam_attention: str = "auto"):
    """(hf-clip extractor, hf-dino extractor, hf-sam segmenter) on random weights of the real sizes
    (``sam_arch``: a key of :data:`SAM_ARCHS` or :data:`SAM2_ARCHS`; ``sam_attention``: hf-sam's
    ``attention`` option, SAM only)."""
    import torch
    import transformers as tf

    from .hf_clip import HfClipExtractor
    from .hf_dino import HfDinoExtractor
    from .hf_sam import HfSam2Segmenter, HfSamSegmenter
    from .sam_attention import apply_attention_option

    cfg = real_configs(quick, sam_arch)
    torch.manual_seed(0)
    clip = tf.CLIPModel(cfg["clip"]).eval().to(device)
    dino = tf.Dinov2Model(cfg["dino"]).eval().to(device)
    two = sam_arch in SAM2_ARCHS
    sam = spread_weights((tf.Sam2Model if two else tf.SamModel)(cfg["sam"])).eval().to(device)
    if not two:
        apply_attention_option(sam, sam_attention, device)
    return (HfClipExtractor(clip, None, cfg["clip"].vision_config.image_size, device=device),
            HfDinoExtractor(dino, 56 if quick else 448, device), (HfSam2Segmenter if two else HfSamSegmenter)(sam, amg, device))


def bench_frame(image: np.ndarray, masks: np.ndarray, clip: Any, dino: Any, sam: Any, amg: bool = True,
                sync: Callable[[], None] | None = None) -> dict[str, float]:
    """Seconds of each stage on one frame (see the module docstring); the models are warmed up first.
    ``sync`` waits for the device's queued work (``torch.cuda.synchronize`` on a GPU), before and
    after each stage, so that a stage whose result stays on the device is timed whole."""
    from gautoao_core.masks import generate_masks

    h, w = image.shape[:2]
    img = ImageInput(rgb=image)
    small = np.zeros((h, w, 3), np.uint8)
    dino.dense(ImageInput(rgb=small))
    clip.embed_masks(img, masks[:2])
    sam.embedding(small)  # another image: the frame's own embedding is still computed (and timed) below
    out: dict[str, float] = {}

    def timed(name: str, fn) -> Any:
        if sync is not None:
            sync()
        c0, t0 = time.process_time(), time.perf_counter()
        res = fn()
        if sync is not None:
            sync()
        out[name] = time.perf_counter() - t0
        # CPU seconds of this process: on a busy shared machine the wall time mostly measures the others
        out[f"{name}_cpu"] = time.process_time() - c0
        log.info(f"{name}: {out[name]:.3f} s wall, {out[name + '_cpu']:.3f} s CPU")
        return res

    # the preprocess stage's work first, the automatic-mask alternative (the longest) last
    timed("sam_embed", lambda: sam.embedding(image))
    prompt = Prompts(points=np.array([[w / 2, h / 2]], np.float32), point_labels=np.array([1]))
    timed("sam_prompted", lambda: sam.segment(img, prompt))
    timed("clip_3_masks", lambda: clip.embed_masks(img, masks[:3]))
    timed("dino", lambda: dino.dense(img))
    timed("clip_masks", lambda: clip.embed_masks(img, masks))
    if amg:
        ms = timed("sam_amg", lambda: generate_masks(sam.mask_decoder(image), h, w, sam.amg))
        out["amg_masks_kept"] = float(sum(len(lm) for lm in ms.levels.values()))
    return out
