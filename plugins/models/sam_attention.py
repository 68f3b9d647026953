"""SAM's image-encoder attention in blocks of queries, for the CPU.

SAM's ViT adds a decomposed relative-position bias to every attention logit:
``bias[(i, j), (ki, kj)] = rel_h[(i, j), ki] + rel_w[(i, j), kj]``. transformers materialises
that bias for all query-key pairs before the softmax; in the four global-attention layers of a
1024 px input that is 12 heads x 4096 x 4096 floats (805 MB) per layer, built, copied and read
again, which is most of those layers' CPU time. :func:`relpos_attention` computes the same
softmax(q k^T + bias) v one block of query rows at a time, adding the two bias terms by
broadcasting into a block of logits small enough to stay in the CPU's cache. The result equals
transformers' up to float rounding (tests/models/test_sam_attention.py compares them).

:func:`use_blocked_attention` swaps this in for the ``forward`` of each ``SamVisionAttention``
of a loaded ``SamModel`` (the module's weights and state dict are untouched); hf-sam does so on
the CPU (option ``attention``, :func:`apply_attention_option`).
"""

from __future__ import annotations

import logging
import types
from typing import Any

log = logging.getLogger(__name__)

#: logits per block (4 MB of float32): one head's 256 queries against a 64x64 grid of keys
BLOCK_ELEMENTS = 1 << 20

_ATTRS = ("qkv", "proj", "num_attention_heads", "scale", "use_rel_pos", "rel_pos_h", "rel_pos_w", "get_rel_pos")


def relpos_attention(q: Any, k: Any, v: Any, rel_h: Any, rel_w: Any, block_elements: int = BLOCK_ELEMENTS) -> Any:
    """softmax(q k^T + bias) v over the keys of an h x w grid, in blocks of whole query rows.

    q, k (B, h*w, C), q already scaled; v (B, h*w, Cv); rel_h (B, h, w, h) and rel_w (B, h, w, w),
    the bias of query (i, j) towards key row ki and key column kj. Returns (B, h*w, Cv)."""
    import torch

    B, N, _ = q.shape
    h, w = rel_h.shape[1], rel_h.shape[2]
    if N != h * w or k.shape[1] != N or rel_w.shape[3] != w or rel_h.shape[3] != h:
        raise ValueError(f"relpos_attention: {N} queries / {k.shape[1]} keys do not fit a {h}x{w} grid "
                         f"(rel_h {tuple(rel_h.shape)}, rel_w {tuple(rel_w.shape)})")
    if h * w * N <= block_elements:  # small grids (SAM's 14x14 windows): several heads per block
        heads, rows = max(1, block_elements // (h * w * N)), h
    else:
        heads, rows = 1, max(1, block_elements // (w * N))
    kt = k.transpose(1, 2)
    # no writes into views of other tensors: a traced copy (torch.onnx, torch.jit) keeps every step
    chunks = []
    for b0 in range(0, B, heads):
        b1 = min(b0 + heads, B)
        blocks = []
        for y0 in range(0, h, rows):
            y1 = min(y0 + rows, h)
            grid = torch.bmm(q[b0:b1, y0 * w:y1 * w], kt[b0:b1]).view(b1 - b0, y1 - y0, w, h, w)
            grid = grid.add_(rel_h[b0:b1, y0:y1, :, :, None]).add_(rel_w[b0:b1, y0:y1, :, None, :])
            probs = torch.softmax(grid.view(b1 - b0, (y1 - y0) * w, N), -1, dtype=torch.float32).to(v.dtype)
            blocks.append(torch.bmm(probs, v[b0:b1]))
        chunks.append(torch.cat(blocks, 1) if len(blocks) > 1 else blocks[0])
    return torch.cat(chunks, 0) if len(chunks) > 1 else chunks[0]


def _blocked_forward(self: Any, hidden_states: Any, output_attentions: Any = None) -> tuple[Any, None]:
    """``SamVisionAttention.forward`` through :func:`relpos_attention` (no attention weights)."""
    import torch

    if self.training or output_attentions:  # dropout or the weights asked for: transformers' own code
        return type(self).forward(self, hidden_states, output_attentions)
    B, h, w, _ = hidden_states.shape
    heads = self.num_attention_heads
    qkv = self.qkv(hidden_states).reshape(B, h * w, 3, heads, -1).permute(2, 0, 3, 1, 4)
    q, k, v = qkv.reshape(3, B * heads, h * w, -1).unbind(0)
    grid_q = q.reshape(B * heads, h, w, -1)  # the bias uses the unscaled query, as transformers does
    rel_h = torch.einsum("bhwc,hkc->bhwk", grid_q, self.get_rel_pos(h, h, self.rel_pos_h))
    rel_w = torch.einsum("bhwc,wkc->bhwk", grid_q, self.get_rel_pos(w, w, self.rel_pos_w))
    out = relpos_attention(q * self.scale, k, v, rel_h, rel_w)
    out = out.reshape(B, heads, h, w, -1).permute(0, 2, 3, 1, 4).reshape(B, h, w, -1)
    return self.proj(out), None


def apply_attention_option(model: Any, attention: str, device: str) -> int:
    """hf-sam's ``attention`` option: :func:`use_blocked_attention` for ``blocked``, and for
    ``auto`` on the CPU; ``transformers`` (or ``auto`` elsewhere) keeps transformers' attention.
    Returns how many modules were switched."""
    if attention == "blocked" or (attention == "auto" and device == "cpu"):
        return use_blocked_attention(model)
    return 0


def use_blocked_attention(model: Any) -> int:
    """Route each relative-position ``SamVisionAttention`` of ``model`` through
    :func:`relpos_attention`; returns how many modules were switched (0 when this transformers'
    SAM attention does not have the attributes it relies on, which is logged)."""
    from transformers.models.sam import modeling_sam

    modules = [m for m in model.modules() if isinstance(m, modeling_sam.SamVisionAttention)]
    missing = sorted({a for m in modules for a in _ATTRS if not hasattr(m, a)})
    if missing:
        log.warning(f"hf-sam: transformers' SamVisionAttention has no {', '.join(missing)}; keeping its own attention")
        return 0
    switched = [m for m in modules if m.use_rel_pos]
    for module in switched:
        module.forward = types.MethodType(_blocked_forward, module)
    return len(switched)
