"""reconstruct.fit in sections: the flat keys of the earlier layout name their new place (exit 2),
and the densify section is the splat strategy's own options."""

from __future__ import annotations

import pytest

from gautoao_core.cli import main
from gautoao_core.config import load_config
from gautoao_core.errors import ConfigError
from gautoao_core.reconstruct.config import RENAMED_FIT_KEYS, SECTION_KEYS, FitConfig, FitDensifyConfig
from gautoao_core.splat.strategy import DensifyOptions


def test_every_renamed_key_points_at_an_option_of_its_section():
    for old, new in RENAMED_FIT_KEYS.items():
        section, leaf = new.split(".")
        assert old not in FitConfig.model_fields, old
        assert leaf in FitConfig.model_fields[section].annotation.model_fields, new
    for key, leaf in SECTION_KEYS.items():
        assert leaf in FitConfig.model_fields[key].annotation.model_fields


@pytest.mark.parametrize(("data", "hint"), [
    ({"lr_means": 1e-3}, "lr_means -> reconstruct.fit.optim.lr_means"),
    ({"densify_from": 5, "ssim_weight": 0.1}, "ssim_weight -> reconstruct.fit.loss.ssim_weight; "
                                              "densify_from -> reconstruct.fit.densify.refine_start_iter"),
    ({"shading": "none"}, "shading: none -> reconstruct.fit.shading.model: none"),
    ({"background": "black"}, "background: black -> reconstruct.fit.background.mode: black"),
])
def test_a_flat_key_fails_naming_the_new_one(data, hint):
    with pytest.raises(ConfigError, match="options moved into sections") as exc:
        load_config(data={"reconstruct": {"fit": data}})
    assert hint in str(exc.value) and "\n" not in str(exc.value)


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
