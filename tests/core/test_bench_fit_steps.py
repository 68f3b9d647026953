"""`gautoao bench fit_steps`: the steps curve's rows and its argument checks."""

from __future__ import annotations

import pytest

from gautoao_core.benchmarks.fit_steps import mean_rows, run
from gautoao_core.cli import main
from gautoao_core.errors import ConfigError


def _row(obj: str, steps: int, psnr: float, miou: float) -> dict:
    return {"object": obj, "steps": steps, "psnr": psnr, "miou": miou, "accuracy": 100.0, "iou3d": miou - 5,
            "cpu_s": 10.0}


def test_mean_rows_average_each_step_count_over_its_objects():
    rows = [_row("mug", 400, 27.0, 80.0), _row("hammer", 400, 29.0, 90.0),
            _row("mug", 800, 28.0, 84.0), _row("hammer", 800, 30.0, 86.0)]
    means = mean_rows(rows)
    assert [m["steps"] for m in means] == [400, 800]
    assert means[0]["psnr"] == pytest.approx(28.0) and means[0]["miou"] == pytest.approx(85.0)
    assert means[1]["iou3d"] == pytest.approx(80.0) and means[1]["psnr"] == pytest.approx(29.0)
    assert means[1]["objects"] == ["mug", "hammer"] and means[1]["cpu_s"] == pytest.approx(20.0)


def test_a_step_count_below_one_is_refused_before_any_work(tmp_path):
    with pytest.raises(ConfigError, match="at least 1"):
        run(steps=[400, 0], objects=["mug"], out=str(tmp_path))
    assert not any(tmp_path.iterdir())


def test_registered_as_a_bench_subcommand(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["bench", "fit_steps", "--help"])
    assert exc.value.code == 0
    assert "--steps" in capsys.readouterr().out
