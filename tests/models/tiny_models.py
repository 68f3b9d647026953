"""Tiny randomly initialised models with the architectures (and attribute names) of the real ones.

* :class:`TinyCLIP`: OpenCLIP's CLIP in miniature: a ViT image tower (patch conv, class token,
  positional embedding, pre-LN blocks, ln_post, proj) and a causal text transformer (token and
  positional embeddings, ln_final, text_projection, the end token picked by argmax of the ids).
* :class:`TinyViT`: a timm-style DINO/DINOv2 ViT: ``patch_embed.patch_size``, class + register
  tokens (``num_prefix_tokens``), positional embedding interpolated to the input grid,
  ``forward_features`` -> (B, prefix + N, dim).
* :class:`TinySam`: segment-anything's Sam in miniature with the same parts and call signatures:
  ``image_encoder.img_size``, ``prompt_encoder`` (random Fourier ``pe_layer``, four point
  embeddings, ``not_a_point_embed``, ``mask_downscaling``, ``no_mask_embed``, ``get_dense_pe``,
  ``forward(points, boxes, masks)``), ``mask_decoder`` (iou + 4 mask tokens, two-way attention,
  upscaling, hypernetwork MLPs, ``predict_masks``, ``forward(..., multimask_output)``),
  ``pixel_mean``/``pixel_std``. Its prompt encoding follows segment-anything's semantics, so the
  ONNX decoder exported by :mod:`gautoao_plugins.models.export` must reproduce it.
These are stand-ins for tests: random weights, meaningless outputs, real shapes and data paths.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn


class Attention(nn.Module):
    def __init__(self, dim: int, heads: int, kv_dim: int | None = None) -> None:
        super().__init__()
        self.heads = heads
        self.q = nn.Linear(dim, dim)
        self.kv = nn.Linear(kv_dim or dim, 2 * dim)
        self.out = nn.Linear(dim, dim)

    def forward(self, x, ctx=None, mask=None):
        ctx = x if ctx is None else ctx
        b, t, d = x.shape
        h = self.heads
        q = self.q(x).reshape(b, t, h, d // h).transpose(1, 2)
        k, v = self.kv(ctx).reshape(b, ctx.shape[1], 2, h, d // h).permute(2, 0, 3, 1, 4)
        att = q @ k.transpose(-1, -2) / math.sqrt(d // h)
        if mask is not None:
            att = att + mask
        y = att.softmax(-1) @ v
        return self.out(y.transpose(1, 2).reshape(b, t, d))


class Block(nn.Module):
    """Pre-LN transformer block (CLIP/ViT)."""

    def __init__(self, dim: int, heads: int) -> None:
        super().__init__()
        self.ln_1, self.attn = nn.LayerNorm(dim), Attention(dim, heads)
        self.ln_2 = nn.LayerNorm(dim)
        self.mlp = nn.Sequential(nn.Linear(dim, 2 * dim), nn.GELU(), nn.Linear(2 * dim, dim))

    def forward(self, x, mask=None):
        x = x + self.attn(self.ln_1(x), mask=mask)
        return x + self.mlp(self.ln_2(x))


class TinyVisual(nn.Module):
    def __init__(self, image_size=32, patch=8, width=32, layers=2, heads=2, output_dim=16) -> None:
        super().__init__()
        self.image_size, self.output_dim = image_size, output_dim
        g = image_size // patch
        self.conv1 = nn.Conv2d(3, width, patch, patch, bias=False)
        self.class_embedding = nn.Parameter(torch.randn(width) * 0.1)
        self.positional_embedding = nn.Parameter(torch.randn(g * g + 1, width) * 0.1)
        self.ln_pre, self.ln_post = nn.LayerNorm(width), nn.LayerNorm(width)
        self.blocks = nn.ModuleList(Block(width, heads) for _ in range(layers))
        self.proj = nn.Parameter(torch.randn(width, output_dim) / math.sqrt(width))

    def forward(self, x):
        x = self.conv1(x).flatten(2).transpose(1, 2)
        cls = self.class_embedding.expand(x.shape[0], 1, -1)
        x = self.ln_pre(torch.cat([cls, x], 1) + self.positional_embedding)
        for blk in self.blocks:
            x = blk(x)
        return self.ln_post(x[:, 0]) @ self.proj


class TinyCLIP(nn.Module):
    def __init__(self, vocab_size: int, context_length=77, width=32, layers=2, heads=2, embed_dim=16, image_size=32) -> None:
        super().__init__()
        self.visual = TinyVisual(image_size=image_size, output_dim=embed_dim)
        self.token_embedding = nn.Embedding(vocab_size, width)
        self.positional_embedding = nn.Parameter(torch.randn(context_length, width) * 0.1)
        self.transformer = nn.ModuleList(Block(width, heads) for _ in range(layers))
        self.ln_final = nn.LayerNorm(width)
        self.text_projection = nn.Parameter(torch.randn(width, embed_dim) / math.sqrt(width))
        self.register_buffer("attn_mask", torch.full((context_length, context_length), float("-inf")).triu(1))

    def encode_image(self, x):
        return self.visual(x)

    def encode_text(self, ids):
        x = self.token_embedding(ids) + self.positional_embedding
        for blk in self.transformer:
            x = blk(x, mask=self.attn_mask)
        x = self.ln_final(x)
        # the end-of-text token has the largest id: its position carries the sentence embedding
        return x[torch.arange(x.shape[0]), ids.argmax(dim=-1)] @ self.text_projection


class PatchEmbed(nn.Module):
    def __init__(self, patch: int, dim: int) -> None:
        super().__init__()
        self.patch_size = (patch, patch)
        self.proj = nn.Conv2d(3, dim, patch, patch)

    def forward(self, x):
        return self.proj(x)


class TinyViT(nn.Module):
    """timm VisionTransformer in miniature (DINOv2 style: class + register tokens, dynamic size)."""

    def __init__(self, patch=4, dim=24, layers=2, heads=2, base_grid=4, reg_tokens=2) -> None:
        super().__init__()
        self.patch_embed = PatchEmbed(patch, dim)
        self.cls_token = nn.Parameter(torch.randn(1, 1, dim) * 0.1)
        self.reg_token = nn.Parameter(torch.randn(1, reg_tokens, dim) * 0.1)
        self.num_prefix_tokens = 1 + reg_tokens
        self.num_features = self.embed_dim = dim
        self.pos_embed = nn.Parameter(torch.randn(1, dim, base_grid, base_grid) * 0.1)
        self.blocks = nn.ModuleList(Block(dim, heads) for _ in range(layers))
        self.norm = nn.LayerNorm(dim)

    def forward_features(self, x):
        x = self.patch_embed(x)
        pos = F.interpolate(self.pos_embed, size=x.shape[-2:], mode="bicubic", align_corners=False)
        x = (x + pos).flatten(2).transpose(1, 2)
        b = x.shape[0]
        x = torch.cat([self.cls_token.expand(b, -1, -1), self.reg_token.expand(b, -1, -1), x], 1)
        for blk in self.blocks:
            x = blk(x)
        return self.norm(x)


# ---------------------------------------------------------------------------------------- SAM --

class RandomPE(nn.Module):
    """Random Fourier features of normalised [0, 1] coordinates (segment-anything's pe_layer)."""

    def __init__(self, num_feats: int) -> None:
        super().__init__()
        self.register_buffer("gaussian", torch.randn(2, num_feats))

    def _pe_encoding(self, coords):
        c = (2 * coords - 1) @ self.gaussian * (2 * math.pi)
        return torch.cat([torch.sin(c), torch.cos(c)], dim=-1)

    def forward(self, size):
        h, w = size
        ys = (torch.arange(h, dtype=torch.float32) + 0.5) / h
        xs = (torch.arange(w, dtype=torch.float32) + 0.5) / w
        grid = torch.stack(torch.meshgrid(xs, ys, indexing="xy"), dim=-1)  # (h, w, 2) xy
        return self._pe_encoding(grid).permute(2, 0, 1)

    def forward_with_coords(self, coords, image_size):
        c = coords.clone()
        c[..., 0] = c[..., 0] / image_size[1]
        c[..., 1] = c[..., 1] / image_size[0]
        return self._pe_encoding(c)


class TinyImageEncoder(nn.Module):
    def __init__(self, img_size=64, patch=8, dim=16) -> None:
        super().__init__()
        self.img_size = img_size
        self.patch = nn.Conv2d(3, dim, patch, patch)
        self.neck = nn.Sequential(nn.Conv2d(dim, dim, 3, padding=1), nn.GELU(), nn.Conv2d(dim, dim, 1))

    def forward(self, x):
        return self.neck(self.patch(x))


class TinyPromptEncoder(nn.Module):
    def __init__(self, dim=16, embedding_size=(8, 8), image_size=(64, 64)) -> None:
        super().__init__()
        self.embed_dim = dim
        self.image_embedding_size = embedding_size
        self.input_image_size = image_size
        self.pe_layer = RandomPE(dim // 2)
        self.num_point_embeddings = 4  # background, foreground, box corner 1, box corner 2
        self.point_embeddings = nn.ModuleList(nn.Embedding(1, dim) for _ in range(4))
        self.not_a_point_embed = nn.Embedding(1, dim)
        self.mask_downscaling = nn.Sequential(nn.Conv2d(1, dim // 4, 2, 2), nn.GELU(), nn.Conv2d(dim // 4, dim, 2, 2))
        self.no_mask_embed = nn.Embedding(1, dim)

    def get_dense_pe(self):
        return self.pe_layer(self.image_embedding_size).unsqueeze(0)

    def _embed_points(self, points, labels, pad: bool):
        points = points + 0.5
        if pad:
            points = torch.cat([points, torch.zeros(points.shape[0], 1, 2)], 1)
            labels = torch.cat([labels, -torch.ones(labels.shape[0], 1)], 1)
        emb = self.pe_layer.forward_with_coords(points, self.input_image_size)
        emb[labels == -1] = 0.0
        emb[labels == -1] += self.not_a_point_embed.weight
        emb[labels == 0] += self.point_embeddings[0].weight
        emb[labels == 1] += self.point_embeddings[1].weight
        return emb

    def _embed_boxes(self, boxes):
        corners = (boxes + 0.5).reshape(-1, 2, 2)
        emb = self.pe_layer.forward_with_coords(corners, self.input_image_size)
        emb[:, 0] += self.point_embeddings[2].weight
        emb[:, 1] += self.point_embeddings[3].weight
        return emb

    def forward(self, points, boxes, masks):
        bs = points[0].shape[0] if points is not None else boxes.shape[0]
        sparse = torch.empty(bs, 0, self.embed_dim)
        if points is not None:
            sparse = torch.cat([sparse, self._embed_points(points[0], points[1], pad=boxes is None)], 1)
        if boxes is not None:
            sparse = torch.cat([sparse, self._embed_boxes(boxes)], 1)
        h, w = self.image_embedding_size
        dense = self.no_mask_embed.weight.reshape(1, -1, 1, 1).expand(bs, -1, h, w) if masks is None else self.mask_downscaling(masks)
        return sparse, dense


class MLP(nn.Module):
    def __init__(self, i, h, o) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(i, h), nn.ReLU(), nn.Linear(h, o))

    def forward(self, x):
        return self.net(x)


class TinyMaskDecoder(nn.Module):
    def __init__(self, dim=16, heads=2) -> None:
        super().__init__()
        self.num_mask_tokens = 4  # one single-mask output + three multimask outputs
        self.iou_token = nn.Embedding(1, dim)
        self.mask_tokens = nn.Embedding(4, dim)
        self.token_self = Attention(dim, heads)
        self.token_to_image = Attention(dim, heads)
        self.image_to_token = Attention(dim, heads)
        self.norm1, self.norm2, self.norm3 = nn.LayerNorm(dim), nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.output_upscaling = nn.Sequential(nn.ConvTranspose2d(dim, dim // 4, 2, 2), nn.GELU(),
                                              nn.ConvTranspose2d(dim // 4, dim // 8, 2, 2), nn.GELU())
        self.output_hypernetworks_mlps = nn.ModuleList(MLP(dim, dim, dim // 8) for _ in range(4))
        self.iou_prediction_head = MLP(dim, dim, 4)
        with torch.no_grad():  # random init gives logits near 0; a trained SAM's span about +-10
            for mlp in self.output_hypernetworks_mlps:
                mlp.net[-1].weight.mul_(300.0)
        with torch.no_grad():  # centre the random IoU predictions near a trained SAM's (~0.8)
            self.iou_prediction_head.net[-1].weight.mul_(0.1)
            self.iou_prediction_head.net[-1].bias.fill_(0.8)

    def predict_masks(self, image_embeddings, image_pe, sparse_prompt_embeddings, dense_prompt_embeddings):
        b = sparse_prompt_embeddings.shape[0]
        out_tokens = torch.cat([self.iou_token.weight, self.mask_tokens.weight], 0).unsqueeze(0).expand(b, -1, -1)
        tokens = torch.cat([out_tokens, sparse_prompt_embeddings], 1)
        src = torch.repeat_interleave(image_embeddings, b, dim=0) + dense_prompt_embeddings
        pos = torch.repeat_interleave(image_pe, b, dim=0)
        _, c, h, w = src.shape
        src_seq = src.flatten(2).transpose(1, 2)
        pos_seq = pos.flatten(2).transpose(1, 2)
        tokens = self.norm1(tokens + self.token_self(tokens))
        tokens = self.norm2(tokens + self.token_to_image(tokens, ctx=src_seq + pos_seq))
        src_seq = self.norm3(src_seq + self.image_to_token(src_seq + pos_seq, ctx=tokens))
        up = self.output_upscaling(src_seq.transpose(1, 2).reshape(b, c, h, w))
        up = up - up.mean(dim=(2, 3), keepdim=True)  # centred, so random weights still give varied masks
        hyper = torch.stack([mlp(tokens[:, 1 + k]) for k, mlp in enumerate(self.output_hypernetworks_mlps)], 1)
        masks = (hyper @ up.flatten(2)).reshape(b, 4, up.shape[2], up.shape[3])
        return masks, self.iou_prediction_head(tokens[:, 0])

    def forward(self, image_embeddings, image_pe, sparse_prompt_embeddings, dense_prompt_embeddings, multimask_output):
        masks, iou = self.predict_masks(image_embeddings, image_pe, sparse_prompt_embeddings, dense_prompt_embeddings)
        sl = slice(1, None) if multimask_output else slice(0, 1)
        return masks[:, sl], iou[:, sl]


class TinySam(nn.Module):
    mask_threshold = 0.0

    def __init__(self, img_size=64, patch=8, dim=16) -> None:
        super().__init__()
        g = img_size // patch
        self.image_encoder = TinyImageEncoder(img_size, patch, dim)
        self.prompt_encoder = TinyPromptEncoder(dim, (g, g), (img_size, img_size))
        self.mask_decoder = TinyMaskDecoder(dim)
        self.register_buffer("pixel_mean", torch.tensor([123.675, 116.28, 103.53]).view(3, 1, 1))
        self.register_buffer("pixel_std", torch.tensor([58.395, 57.12, 57.375]).view(3, 1, 1))
