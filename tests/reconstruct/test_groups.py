"""The fit's optional parameter groups: one step / checkpoint path for all of them."""

from __future__ import annotations

import pytest
import torch

from gautoao_core.reconstruct.config import ReconstructConfig
from gautoao_core.reconstruct.gaussians import GaussianModel
from gautoao_core.reconstruct.groups import ParamGroup
from gautoao_core.reconstruct.init import fused_cloud
from gautoao_core.reconstruct.trainer import Fitter


def _group(project=None) -> ParamGroup:
    return ParamGroup.adam("g", {"a": torch.nn.Parameter(torch.tensor([0.5, 0.5])),
                                 "b": torch.nn.Parameter(torch.tensor(2.0))}, lr=0.1, project=project)


def test_a_step_moves_against_the_gradient_then_projects_and_clears():
    calls = []
    g = _group(project=lambda: calls.append(float(g.tensors["a"].detach()[0])))
    g.tensors["a"].grad = torch.tensor([1.0, -1.0])
    g.step()
    a = g.tensors["a"].detach()
    assert float(a[0]) < 0.5 < float(a[1])  # Adam's first step: lr x sign(grad)
    assert abs(float(a[0]) - 0.4) < 1e-6
    assert float(g.tensors["b"].detach()) == 2.0  # no gradient, no step
    assert calls == [float(a[0])]  # the projection ran after the update
    assert g.tensors["a"].grad is None


def test_state_round_trips_in_place():
    g = _group()
    g.tensors["a"].grad = torch.tensor([1.0, 1.0])
    g.step()
    saved = g.state_dict()
    a_obj = g.tensors["a"]
    for _ in range(3):
        g.tensors["a"].grad = torch.tensor([-1.0, 2.0])
        g.step()
    assert not torch.equal(g.tensors["a"].detach(), saved["tensors"]["a"])
    g.load_state_dict(saved)
    assert g.tensors["a"] is a_obj  # restored in place: the optimiser and the loss keep their references
    assert torch.equal(g.tensors["a"].detach(), saved["tensors"]["a"])
    assert torch.equal(g.optimiser.state[a_obj]["exp_avg"], saved["optimiser"]["state"][0]["exp_avg"])


def _fitter(views, splatter, ckpt=None):
    cfg = ReconstructConfig(iterations=2, fit={"checkpoint_every": 1, "init_max_points": 100})
    cloud = fused_cloud(views, max_points=100)
    return Fitter(views, splatter, cfg, GaussianModel.from_cloud(cloud, 0.5), cloud.extent, ckpt_path=ckpt)


def test_the_fitter_registers_each_group_once_and_checkpoints_them(tiny_views, splatter, tmp_path):
    views = tiny_views.subset([1, 2, 3])
    f = _fitter(views, splatter, tmp_path / "ckpt.pt")
    assert set(f.groups) == {"extrinsic"}  # no R_W_C: no shading; learn_unseen off: no background
    with pytest.raises(ValueError, match="extrinsic"):
        f.register(ParamGroup.adam("extrinsic", {"x": torch.nn.Parameter(torch.zeros(1))}, lr=1.0))
    f.run()
    state = torch.load(tmp_path / "ckpt.pt", weights_only=True)
    assert set(state["groups"]) == {"extrinsic"}
    assert torch.equal(state["groups"]["extrinsic"]["tensors"]["xi"], f.groups["extrinsic"].tensors["xi"].detach())
    assert float(state["groups"]["extrinsic"]["tensors"]["xi"].abs().sum()) == 0.0  # extrinsic.from_step is 100
    again = _fitter(views, splatter, tmp_path / "ckpt.pt")
    assert again.load_checkpoint() and again.step == 2
