"""The fit's Adam: torch.optim.Adam's update bit for bit, through the densification's edits and
checkpoints, without torch.optim's per-call layer."""

from __future__ import annotations

import io

import pytest
import torch

from gautoao_core.reconstruct import groups as groups_mod
from gautoao_core.reconstruct import trainer as trainer_mod
from gautoao_core.reconstruct.adam import Adam
from gautoao_core.splat.strategy import _edit

SHAPES = {"means": (50, 3), "quats": (50, 4), "opacities": (50,), "sh_rest": (50, 0, 3)}
KEEP = torch.arange(50) % 3 != 0  # the rows a prune keeps (33 of 50); 5 clones follow them


def _params(seed: int) -> dict[str, torch.nn.Parameter]:
    g = torch.Generator().manual_seed(seed)
    return {k: torch.nn.Parameter(torch.randn(*s, generator=g)) for k, s in SHAPES.items()}


def _set_grads(*param_sets: dict[str, torch.nn.Parameter], step: int) -> None:
    g = torch.Generator().manual_seed(1000 + step)
    for k in SHAPES:
        shape = param_sets[0][k].shape  # the current row count, after any densification edit
        # a parameter without a gradient this step is left alone, as torch.optim leaves it
        grad = None if (k == "opacities" and step % 4 == 1) else torch.randn(shape, generator=g)
        for ps in param_sets:
            ps[k].grad = None if grad is None else grad.clone()


def _through_a_checkpoint(sd: dict) -> dict:
    """A state dict as a checkpoint gives it back (torch.save, then torch.load with weights_only)."""
    buf = io.BytesIO()
    torch.save(sd, buf)
    buf.seek(0)
    return torch.load(buf, weights_only=True)


def _assert_same(a: dict, b: dict, oa: dict, ob: dict) -> None:
    for k in SHAPES:
        assert torch.equal(a[k].detach(), b[k].detach()), k
        sa, sb = oa[k].state.get(a[k], {}), ob[k].state.get(b[k], {})
        assert set(sa) == set(sb), k
        for name in sa:
            assert torch.equal(sa[name], sb[name]) and sa[name].dtype == sb[name].dtype, (k, name)


@pytest.mark.parametrize("fused", [True, False])
def test_updates_match_torch_optim_through_densification_edits(fused):
    ours, theirs = _params(0), _params(0)
    lrs = {"means": 1e-3, "quats": 1e-2, "opacities": 5e-2, "sh_rest": 2.5e-3}
    oa = {k: Adam([p], lr=lrs[k], eps=1e-15, fused=fused) for k, p in ours.items()}
    ob = {k: torch.optim.Adam([p], lr=lrs[k], eps=1e-15, fused=fused or None) for k, p in theirs.items()}
    for step in range(24):
        _set_grads(ours, theirs, step=step)
        for d in (oa, ob):
            for o in d.values():
                o.step()
                o.zero_grad(set_to_none=True)
        if step == 9:  # what a clone-and-prune does: new Parameters, their optimiser rows moved along
            for ps, opts in ((ours, oa), (theirs, ob)):
                _edit(ps, opts, lambda name, p: torch.cat([p[KEEP], p[:5]]),
                      lambda name, s: torch.cat([s[KEEP], torch.zeros_like(s[:5])]))
            assert ours["means"].shape[0] == 38
        if step == 15:  # the means' learning-rate schedule edits the group in place
            oa["means"].param_groups[0]["lr"] = ob["means"].param_groups[0]["lr"] = 3e-4
        _assert_same(ours, theirs, oa, ob)
    assert not torch.equal(ours["means"].detach(), _params(0)["means"][:38].detach())


@pytest.mark.parametrize("fused", [True, False])
def test_state_dicts_load_into_either_optimiser(fused):
    start = _params(1)
    a = {k: torch.nn.Parameter(v.detach().clone()) for k, v in start.items()}
    ta = {k: torch.optim.Adam([p], lr=1e-2, fused=fused or None) for k, p in a.items()}
    for step in range(3):
        _set_grads(a, step=step)
        for o in ta.values():
            o.step()
    # torch.optim's state into ours, then ours into a fresh torch.optim, and all three continue alike
    b = {k: torch.nn.Parameter(v.detach().clone()) for k, v in a.items()}
    ob = {k: Adam([p], lr=5.0, fused=fused) for k, p in b.items()}
    for k in SHAPES:
        ob[k].load_state_dict(_through_a_checkpoint(ta[k].state_dict()))
        assert ob[k].param_groups[0]["lr"] == 1e-2
    c = {k: torch.nn.Parameter(v.detach().clone()) for k, v in b.items()}
    tc = {k: torch.optim.Adam([p], lr=5.0, fused=fused or None) for k, p in c.items()}
    for k in SHAPES:
        tc[k].load_state_dict(_through_a_checkpoint(ob[k].state_dict()))
    for step in range(3, 7):
        _set_grads(a, b, c, step=step)
        for d in (ta, ob, tc):
            for o in d.values():
                o.step()
    _assert_same(a, b, ta, ob)
    _assert_same(b, c, ob, tc)


def test_a_state_of_other_parameters_is_refused():
    p, q = torch.nn.Parameter(torch.zeros(3)), torch.nn.Parameter(torch.zeros(3))
    two = Adam([p, q], lr=0.1)
    with pytest.raises(ValueError, match="other parameters"):
        Adam([p], lr=0.1).load_state_dict(two.state_dict())


def test_a_fit_is_the_same_as_with_torch_optim(tiny_views, splatter, monkeypatch):
    """The fitter's Gaussians and the extrinsic group after a fit with densification, against the
    same fit stepped by torch.optim.Adam."""
    from gautoao_core.reconstruct.config import ReconstructConfig
    from gautoao_core.reconstruct.gaussians import GaussianModel
    from gautoao_core.reconstruct.init import fused_cloud

    views = tiny_views.subset([0, 2, 4, 6, 8])
    cfg = ReconstructConfig(iterations=60, fit={"init_max_points": 300, "checkpoint_every": 1000,
                                                "densify": {"refine_start_iter": 10, "refine_every": 10, "grow_grad2d": 1e-6}},
                            poses={"extrinsic": {"from_step": 5}})
    cloud = fused_cloud(views, max_points=300)

    def fit():
        f = trainer_mod.Fitter(views, splatter, cfg, GaussianModel.from_cloud(cloud, 0.5), cloud.extent, seed=0)
        return f, f.run()

    ours, res_ours = fit()
    monkeypatch.setattr(trainer_mod, "Adam", lambda params, lr, eps, fused: torch.optim.Adam(
        params, lr=lr, eps=eps, fused=fused or None))
    monkeypatch.setattr(groups_mod.ParamGroup, "adam", classmethod(
        lambda cls, name, tensors, lr, project=None: cls(name, tensors, torch.optim.Adam(list(tensors.values()), lr=lr), project)))
    theirs, res_theirs = fit()
    assert isinstance(theirs.opts["means"], torch.optim.Adam) and isinstance(ours.opts["means"], Adam)
    assert res_ours.densify_log, "the fit should have densified"
    assert res_ours.densify_log == res_theirs.densify_log
    for k, v in ours.params.items():
        assert torch.equal(v.detach(), theirs.params[k].detach()), k
    xi = ours.groups["extrinsic"].tensors["xi"].detach()
    assert float(xi.abs().sum()) > 0
    assert torch.equal(xi, theirs.groups["extrinsic"].tensors["xi"].detach())
