"""The fused (numba) move + colour model equals the torch one (moved_params + rgb_of), values and
gradients, for every shading model, SH degree 0 and 1, with and without the extrinsic move."""

from __future__ import annotations

import pytest
import torch

from gautoao_core.reconstruct.appearance import (
    fused_supported,
    moved_colours,
    moved_colours_fused,
    moved_colours_torch,
    se3_exp,
)


def _case(N, shading_model, n_rest, seed=0):
    g = torch.Generator().manual_seed(seed)
    P = {"means": torch.randn(N, 3, generator=g) * 0.1, "quats": torch.randn(N, 4, generator=g),
         "log_scales": torch.randn(N, 3, generator=g), "logit_opacities": torch.randn(N, generator=g),
         "sh0": torch.randn(N, 3, generator=g), "sh_rest": torch.randn(N, n_rest, 3, generator=g) * 0.2,
         "normals": torch.randn(N, 3, generator=g),
         # shininess exp(1..) and strengths around 0.5: highlights on many Gaussians
         "specular": torch.randn(N, 2, generator=g) + torch.tensor([0.0, 1.0])}
    P = {k: v.requires_grad_(True) for k, v in P.items()}
    shading = None
    if shading_model:
        shading = {"light_W": torch.randn(3, generator=g).requires_grad_(True),
                   "ambient": torch.tensor(0.4, requires_grad=True), "diffuse": torch.tensor(0.7, requires_grad=True),
                   "model": shading_model}
    xi = (torch.randn(6, generator=g) * 0.05).requires_grad_(True)
    R_E_W = torch.linalg.qr(torch.randn(3, 3, generator=g))[0]
    weights = [torch.randn(N, 3, generator=g), torch.randn(N, 4, generator=g), torch.randn(N, 3, generator=g)]
    return P, shading, xi, R_E_W, weights


@pytest.mark.parametrize("shading_model", ["phong", "lambert", None])
@pytest.mark.parametrize("n_rest", [3, 0])
@pytest.mark.parametrize("move", [True, False])
def test_fused_move_and_colour_equal_the_torch_graph(shading_model, n_rest, move):
    P, shading, xi, R_E_W, weights = _case(400, shading_model, n_rest)
    centre = torch.tensor([0.05, -0.1, -0.6])
    wrt = [P[k] for k in ("means", "quats", "sh0", "sh_rest", "normals", "specular")] + [xi]
    if shading is not None:
        wrt += [shading["light_W"], shading["ambient"], shading["diffuse"]]
    results = []
    for fn in (moved_colours_torch, moved_colours_fused):
        M = se3_exp(xi) if move else None
        outs = fn(P, centre, shading, R_E_W, M)
        loss = sum((o * w).sum() for o, w in zip(outs, weights, strict=True))
        grads = torch.autograd.grad(loss, wrt, allow_unused=True, materialize_grads=True)
        results.append(([o.detach() for o in outs], grads))
    (o_t, g_t), (o_f, g_f) = results
    for a, b in zip(o_t, o_f, strict=True):
        assert torch.allclose(a, b, atol=1e-5, rtol=0)  # float32 rounding of exp/log in the highlight
    names = ["means", "quats", "sh0", "sh_rest", "normals", "specular", "xi", "light_W", "ambient", "diffuse"]
    for name, a, b in zip(names, g_t, g_f, strict=False):
        assert a.shape == b.shape, name
        if a.numel():
            assert float((a - b).abs().max()) <= 2e-5 * (float(a.abs().max()) + 1e-9), name
    # the terms are really there: colour depends on the shading, and the move on xi
    if shading_model == "phong":
        assert float(g_f[5].abs().max()) > 0  # highlight gradients reach the specular parameters
    if move:
        assert float(g_f[6].abs().max()) > 0


def test_unsupported_inputs_fall_back_to_torch():
    P, shading, _, R_E_W, _ = _case(10, "lambert", 8)  # SH degree 2
    assert not fused_supported(P, shading)
    outs = moved_colours(P, torch.zeros(3), shading, R_E_W, None, fused=True)
    assert outs[2].grad_fn is not None and "MovedColours" not in type(outs[2].grad_fn).__name__
    P1, *_ = _case(10, "lambert", 3)
    assert fused_supported(P1, shading)
    fused = moved_colours(P1, torch.zeros(3), shading, R_E_W, None, fused=True)
    assert "MovedColours" in type(fused[2].grad_fn).__name__
    plain = moved_colours(P1, torch.zeros(3), shading, R_E_W, None, fused=False)
    assert "MovedColours" not in type(plain[2].grad_fn).__name__
