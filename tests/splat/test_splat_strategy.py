"""Clone / split / prune with optimizer state carried over."""

from __future__ import annotations

import math

import torch

from gautoao_core.splat.strategy import DensifyOptions, DensifyStrategy


def _setup():
    torch.manual_seed(0)
    params = {
        "means": torch.nn.Parameter(torch.zeros(4, 3)),
        "quats": torch.nn.Parameter(torch.tensor([[1.0, 0, 0, 0]] * 4)),
        "scales": torch.nn.Parameter(torch.log(torch.tensor([[0.001] * 3, [0.001] * 3, [0.05] * 3, [0.001] * 3]))),
        "opacities": torch.nn.Parameter(torch.tensor([2.0, 2.0, 2.0, -8.0])),  # the last is nearly transparent
        "colors": torch.nn.Parameter(torch.rand(4, 7)),
    }
    opts = {k: torch.optim.Adam([v], lr=1e-3) for k, v in params.items()}
    loss = sum(v.sum() for v in params.values())
    loss.backward()
    for o in opts.values():
        o.step()
    return params, opts


def _meta(grad_rows):
    m2 = torch.zeros(1, 4, 2, requires_grad=True)
    m2.grad = torch.zeros(1, 4, 2)
    m2.grad[0, grad_rows, 0] = 1e-2
    return {"means2d": m2, "radii": torch.ones(1, 4, 2, dtype=torch.int32), "width": 32, "height": 32, "n_cameras": 1}


def test_clone_split_prune_and_optimizer_state():
    params, opts = _setup()
    s = DensifyStrategy(DensifyOptions(refine_start_iter=0, refine_every=10, reset_every=1000), scene_scale=1.0)
    state = s.initialize_state()
    s.step_post_backward(params, opts, state, 5, _meta([0, 2]))  # statistics only
    assert params["means"].shape[0] == 4
    done = s.step_post_backward(params, opts, state, 10, _meta([0, 2]))
    assert done == {"cloned": 1, "split": 1, "pruned": 1}
    n = 4 + 1 + 1 - 1  # clone adds one, split replaces one by two, prune drops one
    for k, v in params.items():
        assert v.shape[0] == n, k
        st = opts[k].state[v]
        assert st["exp_avg"].shape == v.shape and st["exp_avg_sq"].shape == v.shape
        assert opts[k].param_groups[0]["params"][0] is v
    # split children are smaller by 1.6 and the big original is gone
    sc = torch.exp(params["scales"].detach()).amax(dim=-1)
    assert torch.isclose(sc, torch.tensor(0.05 / 1.6), rtol=1e-2).sum() == 2 and not torch.isclose(sc, torch.tensor(0.05), rtol=1e-2).any()
    assert (torch.sigmoid(params["opacities"].detach()) > 0.005).all()
    # the optimizer keeps working on the new tensors
    sum(v.sum() for v in params.values()).backward()
    for o in opts.values():
        o.step()
    assert state["grad2d"].shape == (n,) and (state["grad2d"] == 0).all()


def test_opacity_reset():
    params, opts = _setup()
    s = DensifyStrategy(DensifyOptions(refine_start_iter=10_000, reset_every=100))
    state = s.initialize_state()
    s.step_post_backward(params, opts, state, 100, _meta([]))
    o = torch.sigmoid(params["opacities"].detach())
    assert (o <= 0.01 + 1e-6).all() and math.isclose(float(o[0]), 0.01, rel_tol=1e-4)
    assert (opts["opacities"].state[params["opacities"]]["exp_avg"] == 0).all()
