"""configs/real_hf.yaml end to end on real RealSense frames with the tiny transformers checkpoints.

The capture is a few frames of shared/data/apc-shelf-scene-0000 converted by the project's
converter: it has no labels/ folder and no labels.json, so this run proves that preprocess,
reconstruct and query need no ground truth and that the hf-* plugins run on real images. The
answers of random weights mean nothing; what is checked is that every stage runs and writes its files.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from gautoao_core.cli import main

REPO = Path(__file__).resolve().parents[2]
APC = REPO.parent / "shared" / "data" / "apc-shelf-scene-0000"  # tests/conftest.py's SHARED_DATA
FRAMES = (0, 5, 10)


@pytest.fixture(scope="module")
def apc_capture(tmp_path_factory) -> Path:
    if not (APC / "cam.info.txt").is_file():
        pytest.skip("shared/data/apc-shelf-scene-0000 is not present")
    from gautoao_core.datasets.apc import convert_apc

    src = tmp_path_factory.mktemp("apc_src")
    shutil.copy(APC / "cam.info.txt", src)
    for i in FRAMES:
        for kind in ("color", "depth"):
            shutil.copy(APC / f"frame-{i:06d}.{kind}.png", src)
    cap = convert_apc(src, tmp_path_factory.mktemp("apc") / "capture")
    assert not (cap / "labels").exists() and not (cap / "labels.json").exists()
    return cap


def _overrides(cap: Path, clip: Path, dino: Path, sam: Path) -> list[str]:
    sets = {"capture.input": cap, "preprocess.clip.model": clip, "preprocess.dino.model": dino,
            "preprocess.segmenter.model": sam, "preprocess.dino.input_long_side": 112,
            "preprocess.feature_stride": 4, "preprocess.mask_stride": 2, "preprocess.dino_pca_dim": 8,
            "preprocess.theta_d": 0.0, "preprocess.isolation.min_inside": 0.0,
            "preprocess.isolation.min_part_overlap": 0.0,
            "reconstruct.iterations": 20, "reconstruct.fit.downscale": 8, "reconstruct.fit.init_max_points": 1500,
            "reconstruct.fit.densify.refine_start_iter": 1000, "reconstruct.poses.extrinsic.optimise": "false",
            "reconstruct.fit.background.mode": "black", "query.heatmap_views": 1, "query.heatmap_width": 64,
            "query.two_stage.view_size": 32}
    out: list[str] = []
    for k, v in sets.items():
        out += ["-o", f"{k}={v}"]
    return out


@pytest.mark.slow
def test_real_hf_preset_runs_on_real_frames_without_labels(apc_capture, hf_clip_dir, hf_dino_dir, hf_sam_dir,
                                                           tmp_path, capsys):
    run = tmp_path / "run"
    args = ["run", str(REPO / "configs" / "real_hf.yaml"), "--out", str(run),
            *_overrides(apc_capture, hf_clip_dir, hf_dino_dir, hf_sam_dir)]
    assert main(args) == 0, capsys.readouterr().err
    index = json.loads((run / "preprocess" / "frames.json").read_text())
    assert len(index["frames"]) == len(FRAMES) and any(f["used"] for f in index["frames"])
    assert index["clip_dim"] == 16 and index["dino_model_dim"] == 32
    results = list((run / "results").glob("*/result.json"))
    assert len(results) == 1
    result = json.loads(results[0].read_text())
    assert result["task"] == "pick up the box" and result["part"] == "box"


def test_missing_checkpoint_is_exit_2_with_the_fetch_command(apc_capture, tmp_path, capsys):
    args = ["run", str(REPO / "configs" / "real_hf.yaml"), "--out", str(tmp_path / "run"),
            "-o", f"capture.input={apc_capture}", "-o", "preprocess.segmenter.model=nobody-gautoao/sam"]
    assert main(args) == 2
    assert "hf download nobody-gautoao/sam" in capsys.readouterr().err


@pytest.mark.parametrize("preset", ["real_hf.yaml", "ur3_d435i.yaml"])
def test_presets_name_the_hf_plugins_and_recommended_checkpoints(preset, capsys, calibrated_preset):
    from gautoao_core.config import load_config, resolve
    from gautoao_core.registry import load_registry

    path = calibrated_preset(preset) if preset == "ur3_d435i.yaml" else REPO / "configs" / preset
    assert main(["config", "validate", str(path)]) == 0
    cfg = resolve(load_config(path), load_registry()).preprocess
    assert (cfg.segmenter.plugin, cfg.clip.plugin, cfg.dino.plugin) == ("hf-sam", "hf-clip", "hf-dino")
    assert (cfg.segmenter.options.model, cfg.clip.options.model, cfg.dino.options.model) == (
        "facebook/sam-vit-base", "openai/clip-vit-base-patch16", "facebook/dinov2-small")
