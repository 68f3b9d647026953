"""Stopping the fit on a plateau of its loss (reconstruct.fit.plateau)."""

from __future__ import annotations

import math

import pytest

from gautoao_core.reconstruct.config import ReconstructConfig
from gautoao_core.reconstruct.gaussians import GaussianModel
from gautoao_core.reconstruct.init import fused_cloud
from gautoao_core.reconstruct.plateau import PlateauStop
from gautoao_core.reconstruct.trainer import Fitter

pytestmark = pytest.mark.filterwarnings("ignore:.*The TBB threading layer:numba.core.errors.NumbaWarning")


def _first_flat(stop: PlateauStop, losses: list[float]) -> int | None:
    for i, v in enumerate(losses):
        if stop.update(v):
            return i
    return None


def test_a_falling_loss_that_swings_with_the_view_is_not_flat():
    # 5 % lower per 10-step window, plus a swing of +-20 % between alternating views
    losses = [math.exp(-0.005 * t) * (1.2 if t % 2 else 0.8) for t in range(400)]
    assert _first_flat(PlateauStop(10, 0.01), losses) is None


def test_the_loss_going_flat_stops_within_two_windows_and_not_before():
    falling = [math.exp(-0.01 * t) for t in range(200)]
    flat = [falling[-1] * (1.1 if t % 2 else 0.9) for t in range(100)]  # flat mean, swinging views
    first = _first_flat(PlateauStop(10, 0.01), falling + flat)
    assert first is not None and len(falling) <= first <= len(falling) + 20


def test_a_window_below_one_step_is_refused():
    with pytest.raises(ValueError, match="at least 1"):
        PlateauStop(0, 0.01)


def _fitter(views, splatter, tmp_path, window):
    cfg = ReconstructConfig(iterations=60, fit={"densify": {"refine_start_iter": 10, "refine_every": 10, "stop_frac": 0.3},
                                                 "plateau": {"window": window, "min_gain": 0.9}, "checkpoint_every": 50})
    cloud = fused_cloud(views, max_points=300)
    return Fitter(views, splatter, cfg, GaussianModel.from_cloud(cloud, 0.5), cloud.extent, seed=0,
                  ckpt_path=tmp_path / "ckpt.pt")


@pytest.mark.slow
def test_the_fit_stops_on_the_plateau_after_densification_and_resumes_as_finished(tiny_views, splatter, tmp_path):
    views = tiny_views.subset([1, 2, 4, 6, 8])
    # min_gain 0.9: any loss that has not fallen 90 % in a window is flat, so the fit stops at the first
    # logged step once densification (to step 18) is over and two windows of 5 steps are in (step 28)
    res = _fitter(views, splatter, tmp_path, 5).run()
    assert res.steps == 30 and res.history[-1]["step"] == 30 and math.isfinite(res.history[-1]["psnr"])
    again = _fitter(views, splatter, tmp_path, 5).run(resume=True)
    assert again.steps == 30  # the checkpoint holds a finished fit: nothing more is fitted
    full = _fitter(views, splatter, tmp_path / "off", 0).run()
    assert full.steps == 60
