"""reconstruct.fit in sections: the flat keys of the earlier layout name their new place (exit 2),
and the densify section is the splat strategy's own options."""

from __future__ import annotations

import pytest

from gautoao_core.cli import main
from gautoao_core.config import load_config
from gautoao_core.errors import ConfigError
from gautoao_core.reconstruct.config import (
    RENAMED_FIT_KEYS,
    RENAMED_POSE_KEYS,
    SECTION_KEYS,
    FitConfig,
    FitDensifyConfig,
    PoseConfig,
)
from gautoao_core.splat.strategy import DensifyOptions


@pytest.mark.parametrize(("model", "table"), [(FitConfig, RENAMED_FIT_KEYS), (PoseConfig, RENAMED_POSE_KEYS)])
def test_every_renamed_key_points_at_an_option_of_its_section(model, table):
    for old, new in table.items():
        section, leaf = new.split(".")
        assert old not in model.model_fields, old
        assert leaf in model.model_fields[section].annotation.model_fields, new
    for key, leaf in SECTION_KEYS.items():
        assert leaf in FitConfig.model_fields[key].annotation.model_fields


@pytest.mark.parametrize(("data", "hint"), [
    ({"fit": {"lr_means": 1e-3}}, "reconstruct.fit.lr_means -> reconstruct.fit.optim.lr_means"),
    ({"fit": {"densify_from": 5, "ssim_weight": 0.1}},
     "reconstruct.fit.ssim_weight -> reconstruct.fit.loss.ssim_weight; "
     "reconstruct.fit.densify_from -> reconstruct.fit.densify.refine_start_iter"),
    ({"fit": {"shading": "none"}}, "reconstruct.fit.shading: none -> reconstruct.fit.shading.model: none"),
    ({"fit": {"background": "black"}}, "reconstruct.fit.background: black -> reconstruct.fit.background.mode: black"),
    ({"poses": {"icp_rounds": 3, "optimise_extrinsic": False}},
     "reconstruct.poses.icp_rounds -> reconstruct.poses.icp.rounds; "
     "reconstruct.poses.optimise_extrinsic -> reconstruct.poses.extrinsic.optimise"),
])
def test_a_flat_key_fails_naming_the_new_one(data, hint):
    with pytest.raises(ConfigError, match="options moved; set") as exc:
        load_config(data={"reconstruct": data})
    assert hint in str(exc.value) and "\n" not in str(exc.value)


def test_the_pose_sections_take_their_values():
    poses = load_config(data={"reconstruct": {"poses": {"refine": "icp", "icp": {"rounds": 3},
                                                        "extrinsic": {"optimise": False, "from_step": 7}}}}
                        ).reconstruct.poses
    assert (poses.icp.rounds, poses.icp.max_distance_m, poses.extrinsic.optimise, poses.extrinsic.from_step) == (
        3, 0.01, False, 7)


def test_an_old_override_exits_2_on_the_cli(capsys):
    assert main(["config", "show", "-o", "reconstruct.fit.lr_background=0.1"]) == 2
    assert "reconstruct.fit.background.lr" in capsys.readouterr().err
    assert main(["config", "show", "-o", "reconstruct.fit.background.lr=0.1"]) == 0
    assert "0.1" in capsys.readouterr().out


def test_the_sections_take_their_values():
    fit = load_config(data={"reconstruct": {"fit": {"shading": {"model": "lambert"}, "background": {"mode": "black"},
                                                    "optim": {"lr_sh": 1e-3}, "densify": {"grow_grad2d": 3e-4}}}}
                      ).reconstruct.fit
    assert (fit.shading.model, fit.background.mode, fit.optim.lr_sh) == ("lambert", "black", 1e-3)
    assert fit.densify.strategy_options(100).grow_grad2d == 3e-4


def test_densify_defaults_are_the_fits_and_the_stop_follows_the_iterations():
    d = FitDensifyConfig()
    assert d.strategy_options(1200) == DensifyOptions(
        prune_opa=0.01, grow_grad2d=2e-4, grow_scale3d=0.01, refine_start_iter=100, refine_stop_iter=900,
        refine_every=100, reset_every=10 ** 9)
    assert d.stop_step(80) == 60 and d.max_gaussians == 100_000
    fixed = FitDensifyConfig(refine_stop_iter=500)
    assert fixed.stop_step(80) == 500 and fixed.strategy_options(80).refine_stop_iter == 500
    with pytest.raises(ValueError, match="max_gaussians"):
        FitDensifyConfig(max_gaussians=10)
