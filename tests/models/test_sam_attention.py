"""SAM's encoder attention in query blocks (plugins/models/sam_attention.py) against the plain
computation and against transformers' SamVisionAttention on the tiny checkpoint."""

from __future__ import annotations

import logging
import warnings

import numpy as np
import pytest
import torch
from gautoao_plugins.models import sam_attention
from gautoao_plugins.models.sam import sam_input
from gautoao_plugins.models.sam_attention import relpos_attention, use_blocked_attention
from hf_tiny import SAM_SIZE


def _plain(q, k, v, rel_h, rel_w):
    B, N, _ = q.shape
    h, w = rel_h.shape[1:3]
    bias = (rel_h[:, :, :, :, None] + rel_w[:, :, :, None, :]).reshape(B, N, N)
    return torch.softmax(q @ k.transpose(1, 2) + bias, -1) @ v


@pytest.mark.parametrize("block_elements", [1, 70, 35 * 35, 10 ** 6])  # one row / a few rows / one head / all heads
def test_blocks_give_the_plain_attention(block_elements):
    g = torch.Generator().manual_seed(0)
    B, h, w, C, Cv = 3, 5, 7, 8, 6
    q, k = torch.randn(B, h * w, C, generator=g), torch.randn(B, h * w, C, generator=g)
    v = torch.randn(B, h * w, Cv, generator=g)
    rel_h, rel_w = 2 * torch.randn(B, h, w, h, generator=g), 2 * torch.randn(B, h, w, w, generator=g)
    got = relpos_attention(q, k, v, rel_h, rel_w, block_elements)
    torch.testing.assert_close(got, _plain(q, k, v, rel_h, rel_w), rtol=1e-5, atol=1e-6)
    # the bias matters: without it the answer is another one
    assert not torch.allclose(got, _plain(q, k, v, 0 * rel_h, 0 * rel_w), atol=1e-3)


def test_a_grid_that_does_not_fit_the_tokens_is_refused():
    q = torch.zeros(1, 12, 4)
    with pytest.raises(ValueError, match="3x5 grid"):
        relpos_attention(q, q, q, torch.zeros(1, 3, 5, 3), torch.zeros(1, 3, 5, 5))


def _encoder_attention(model):
    from transformers.models.sam.modeling_sam import SamVisionAttention

    return [m for m in model.modules() if isinstance(m, SamVisionAttention)]


def test_the_switched_encoder_matches_transformers(hf_sam_dir, rgb, monkeypatch):
    from transformers import SamModel

    ref = SamModel.from_pretrained(hf_sam_dir).eval()
    model = SamModel.from_pretrained(hf_sam_dir).eval()
    assert use_blocked_attention(model) == len(_encoder_attention(model)) == 2  # a windowed and a global layer
    assert all("forward" in vars(m) for m in _encoder_attention(model))
    x = torch.from_numpy(sam_input(rgb, SAM_SIZE))
    with torch.inference_mode():
        want, got = ref.get_image_embeddings(x), model.get_image_embeddings(x)
    assert want.abs().max() > 0.5  # the tiny checkpoint's embeddings are of order one
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-5)
    # training (dropout) or attention weights asked for: transformers' own forward answers
    attn = model.vision_encoder.layers[1].attn
    calls = []
    monkeypatch.setattr(type(attn), "forward", lambda self, h, output_attentions=None: calls.append(output_attentions) or (h, "own"))
    hidden = torch.randn(1, SAM_SIZE // 8, SAM_SIZE // 8, 32)
    assert attn(hidden, output_attentions=True)[1] == "own" and calls == [True]
    attn.train()
    assert attn(hidden)[1] == "own" and calls == [True, None]
    attn.eval()
    assert attn(hidden)[1] is None and len(calls) == 2

def test_an_unknown_transformers_layout_keeps_its_attention(hf_sam_dir, monkeypatch, caplog):
    from transformers import SamModel

    model = SamModel.from_pretrained(hf_sam_dir).eval()
    monkeypatch.setattr(sam_attention, "_ATTRS", sam_attention._ATTRS + ("renamed_in_a_later_release",))
    with caplog.at_level(logging.WARNING):
        assert use_blocked_attention(model) == 0
    assert "renamed_in_a_later_release" in caplog.text
    assert not any("forward" in vars(m) for m in _encoder_attention(model))


@pytest.mark.parametrize("attention, switched", [("auto", True), ("blocked", True), ("transformers", False)])
def test_hf_sam_attention_option(attention, switched, hf_sam_dir, models_registry, rgb):
    seg = models_registry.create("segmenter", "hf-sam", {"model": str(hf_sam_dir), "attention": attention})
    assert all(("forward" in vars(m)) == switched for m in _encoder_attention(seg.model))
    other = models_registry.create("segmenter", "hf-sam", {"model": str(hf_sam_dir), "attention": "transformers"})
    np.testing.assert_allclose(seg.embedding(rgb).numpy(), other.embedding(rgb).numpy(), rtol=1e-5, atol=1e-5)
    assert seg.identity() != other.identity() or not switched  # the option is part of the per-frame cache key


def test_a_traced_copy_keeps_the_bias(tmp_path):
    """torch.onnx's tracer drops in-place writes into views; the blocks must not rely on them."""
    import onnxruntime as ort

    class Attention(torch.nn.Module):
        def forward(self, q, k, v, rel_h, rel_w):
            return relpos_attention(q, k, v, rel_h, rel_w, 70)

    g = torch.Generator().manual_seed(1)
    B, h, w = 2, 5, 7
    args = (torch.randn(B, h * w, 8, generator=g), torch.randn(B, h * w, 8, generator=g),
            torch.randn(B, h * w, 6, generator=g), torch.randn(B, h, w, h, generator=g),
            torch.randn(B, h, w, w, generator=g))
    path = tmp_path / "attention.onnx"
    with warnings.catch_warnings():  # the legacy exporter's deprecation and tracer warnings
        warnings.simplefilter("ignore")
        torch.onnx.export(Attention(), args, str(path), opset_version=17, dynamo=False)
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    got = session.run(None, {i.name: a.numpy() for i, a in zip(session.get_inputs(), args, strict=True)})[0]
    np.testing.assert_allclose(got, _plain(*args).numpy(), rtol=1e-5, atol=1e-5)
