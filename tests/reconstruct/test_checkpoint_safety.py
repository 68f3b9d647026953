"""A fit checkpoint is data: ``--resume`` loads it as tensors only, and refuses anything else (exit 2)."""

from __future__ import annotations

import os

import pytest
import torch
import yaml

from gautoao_core.cli import main

pytestmark = pytest.mark.filterwarnings("ignore:.*The TBB threading layer:numba.core.errors.NumbaWarning")


class _Payload:
    """Unpickling this calls os.system: what a crafted checkpoint in a shared run folder would do."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch '{self.marker}'",))


def _config(tmp_path, tiny_capture):
    cfg = tmp_path / "run.yaml"
    cfg.write_text(yaml.safe_dump({
        "stages": ["reconstruct"], "capture": {"input": str(tiny_capture)},
        "reconstruct": {"iterations": 20, "splatter": {"plugin": "cpu", "threads": 1},
                        "fit": {"checkpoint_every": 10, "init_max_points": 200}, "lift": {"mode": "none"}}}))
    return cfg


def test_resume_refuses_a_pickled_payload_and_still_resumes_its_own_checkpoints(tmp_path, tiny_capture, capsys):
    cfg, run = _config(tmp_path, tiny_capture), tmp_path / "run"
    assert main(["run", str(cfg), "--out", str(run)]) == 0
    ckpt = run / "scene" / "ckpt.pt"
    assert ckpt.is_file()
    # a checkpoint written by this code resumes (here: the finished fit, nothing left to do)
    capsys.readouterr()
    assert main(["run", str(cfg), "--out", str(run), "--resume"]) == 0
    assert "[reconstruct] resumed the fit at step 20/20" in capsys.readouterr().err

    marker = tmp_path / "code-ran"
    state = torch.load(ckpt, weights_only=True)
    state["history"] = [_Payload(str(marker))]  # a valid checkpoint with one crafted entry
    torch.save(state, ckpt)
    assert main(["run", str(cfg), "--out", str(run), "--resume"]) == 2
    err = capsys.readouterr().err
    assert not marker.exists()
    assert str(ckpt) in err and "delete it, or rerun without --resume" in err
    assert "Traceback" not in err


def test_a_truncated_checkpoint_is_named_not_a_traceback(tmp_path, tiny_capture, capsys):
    cfg, run = _config(tmp_path, tiny_capture), tmp_path / "run"
    assert main(["run", str(cfg), "--out", str(run)]) == 0
    ckpt = run / "scene" / "ckpt.pt"
    ckpt.write_bytes(ckpt.read_bytes()[:100])
    capsys.readouterr()
    assert main(["run", str(cfg), "--out", str(run), "--resume"]) == 2
    assert str(ckpt) in capsys.readouterr().err


def test_a_checkpoint_of_this_fit_missing_entries_is_named(tiny_views, splatter, tmp_path):
    from gautoao_core.errors import GautoaoError
    from gautoao_core.reconstruct.config import ReconstructConfig
    from gautoao_core.reconstruct.gaussians import GaussianModel
    from gautoao_core.reconstruct.init import fused_cloud
    from gautoao_core.reconstruct.trainer import Fitter

    views = tiny_views.subset([1, 2])
    cfg = ReconstructConfig(iterations=4, fit={"checkpoint_every": 2, "init_max_points": 100})
    cloud = fused_cloud(views, max_points=100)

    def fitter():
        return Fitter(views, splatter, cfg, GaussianModel.from_cloud(cloud, 0.5), cloud.extent, seed=0, ckpt_path=tmp_path / "ckpt.pt")

    fitter().run()
    state = torch.load(tmp_path / "ckpt.pt", weights_only=True)
    del state["opts"]
    torch.save(state, tmp_path / "ckpt.pt")
    with pytest.raises(GautoaoError, match=r"ckpt.pt lacks opts; delete it, or rerun without --resume"):
        fitter().run(resume=True)
