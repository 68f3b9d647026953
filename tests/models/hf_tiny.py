"""Tiny random Hugging Face models built from the real transformers config classes.

Each builder writes a checkpoint folder in the transformers layout (``save_pretrained``: config.json,
model.safetensors, and for CLIP the tokenizer files and preprocessor_config.json), which the hf-*
plugins then load through their real loading path. The widths are small (32-64) and there are two
layers, so a folder is written in well under a second; the weights are random.
"""

from __future__ import annotations

import json
from pathlib import Path

CLIP_SIZE = 32
SAM_SIZE = 64


def clip_tokenizer(bpe_file: Path):
    """A transformers CLIPTokenizer with the vocabulary of the project's ClipTokenizer on ``bpe_file``."""
    from gautoao_plugins.models.clip_tokenizer import ClipTokenizer
    from transformers import CLIPTokenizer

    ours = ClipTokenizer(bpe_file)
    merges = sorted(ours.ranks, key=ours.ranks.get)
    return CLIPTokenizer(vocab=dict(ours.encoder), merges=merges), ours


def save_clip(folder: Path, bpe_file: Path, model_type: str = "clip", seed: int = 0) -> Path:
    """A 2-layer CLIP (or SigLIP) with 32-wide towers, 16-dim joint space, 32x32 input, 16 text positions."""
    import torch
    from transformers import CLIPConfig, CLIPModel, SiglipConfig, SiglipModel

    tok, ours = clip_tokenizer(bpe_file)
    common = dict(hidden_size=32, intermediate_size=64, num_hidden_layers=2, num_attention_heads=2)
    text = dict(common, vocab_size=ours.vocab_size, max_position_embeddings=16,
                bos_token_id=ours.sot_id, eos_token_id=ours.eot_id, pad_token_id=ours.eot_id)
    vision = dict(common, image_size=CLIP_SIZE, patch_size=8)
    torch.manual_seed(seed)
    if model_type == "siglip":
        model = SiglipModel(SiglipConfig(text_config=dict(text, projection_size=32), vision_config=vision))
        mean = std = [0.5, 0.5, 0.5]
    else:
        model = CLIPModel(CLIPConfig(text_config=text, vision_config=vision, projection_dim=16))
        mean, std = [0.48145466, 0.4578275, 0.40821073], [0.26862954, 0.26130258, 0.27577711]
    model.eval().save_pretrained(folder)
    tok.save_pretrained(folder)
    (folder / "preprocessor_config.json").write_text(json.dumps({"image_mean": mean, "image_std": std}))
    return folder


def save_dino(folder: Path, model_type: str = "dinov2", seed: int = 1) -> Path:
    """A 2-layer DINOv2 (patch 4, width 32; ``dinov2_with_registers`` / ``dinov3_vit`` with 2 registers)."""
    import torch
    import transformers as tf

    common = dict(hidden_size=32, intermediate_size=64, num_hidden_layers=2, num_attention_heads=2, patch_size=4)
    torch.manual_seed(seed)
    if model_type == "dinov3_vit":
        model = tf.DINOv3ViTModel(tf.DINOv3ViTConfig(**common, image_size=32, num_register_tokens=2))
    elif model_type == "dinov2_with_registers":
        model = tf.Dinov2WithRegistersModel(tf.Dinov2WithRegistersConfig(**common, image_size=32, num_register_tokens=2))
    else:
        model = tf.Dinov2Model(tf.Dinov2Config(**common, image_size=32))
    model.eval().save_pretrained(folder)
    return folder


def save_sam(folder: Path, seed: int = 2) -> Path:
    """A SAM with a 2-layer 32-wide ViT on 64x64 input (8x8 patches -> 8x8 embedding of 32 channels)."""
    import torch
    from transformers import SamConfig, SamModel

    hidden = 32
    vision = dict(hidden_size=32, intermediate_size=64, num_hidden_layers=2, num_attention_heads=2, image_size=SAM_SIZE,
                  patch_size=8, output_channels=hidden, window_size=4, global_attn_indexes=[1],
                  num_pos_feats=hidden // 2, mlp_dim=64)
    prompt = dict(hidden_size=hidden, image_size=SAM_SIZE, patch_size=8, mask_input_channels=8)
    decoder = dict(hidden_size=hidden, num_attention_heads=2, mlp_dim=64, iou_head_hidden_dim=32)
    torch.manual_seed(seed)
    model = SamModel(SamConfig(vision_config=vision, prompt_encoder_config=prompt, mask_decoder_config=decoder))
    with torch.no_grad():  # transformers' init leaves logits near 1e-4; spread them so masks have edges
        for name, param in model.named_parameters():
            if param.ndim > 1 and "layer_norm" not in name:
                param.normal_(0.0, 1.0 / param.shape[-1] ** 0.5)
        model.mask_decoder.iou_prediction_head.proj_out.bias.fill_(0.8)  # predicted IoUs near 0.8, as SAM's
    model.eval().save_pretrained(folder)
    return folder


SAM2_SIZE = 128


def save_sam2(folder: Path, seed: int = 3) -> Path:
    """A SAM 2 with a 4-stage Hiera of 16-128 channels on 128x128 input (feature maps 32, 16, 8):
    the tiny config of ``gautoao bench models --quick``, weights spread as its benchmark's."""
    import torch
    from gautoao_plugins.models.hf_bench import sam2_config, spread_weights
    from transformers import Sam2Model

    torch.manual_seed(seed)
    model = spread_weights(Sam2Model(sam2_config(True, {})))
    assert model.config.prompt_encoder_config.image_size == SAM2_SIZE
    with torch.no_grad():
        model.mask_decoder.iou_prediction_head.proj_out.bias.fill_(2.0)  # sigmoid: predicted IoUs near 0.88
    model.eval().save_pretrained(folder)
    return folder
