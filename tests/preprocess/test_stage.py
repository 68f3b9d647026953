"""The preprocess stage alone (`stages: [capture, preprocess]` with mock plugins): layout, report, cache."""

import json

import numpy as np
import pytest
from log_capture import log_lines

from gautoao_core.config import load_config
from gautoao_core.pipeline import run_pipeline
from gautoao_core.preprocess.io import load_frame_features, load_frames_index, load_object_mask

CFG = {
    "stages": ["capture", "preprocess"],
    "capture": {"camera": {"plugin": "mock", "width": 32, "height": 24}, "arm": {"plugin": "mock"},
                "trajectory": {"steps": 3, "tilt_joint": None},
                "loop": {"settle_s": 0, "poll_s": 0, "frames_per_pose": 1}},
    # mock camera: T_W_C puts the camera 0.5 m before the E origin, constant depth 0.5 m
    "preprocess": {"segmenter": {"plugin": "mock"}, "clip": {"plugin": "mock-clip"}, "dino": {"plugin": "mock-dino"},
                   "isolation": {"center_E": [0, 0, 0], "radius_m": 0.3}},
}


def _run(reg, out, stages=("capture", "preprocess"), **over):
    data = json.loads(json.dumps(CFG))
    data["stages"] = list(stages)
    for k, v in over.items():
        data["preprocess"][k] = v
    with log_lines() as logs:
        run_pipeline(load_config(data=data), reg, out)
    return logs


def test_preprocess_layout_and_cache(mock_registry, tmp_path):
    out = tmp_path / "run"
    _run(mock_registry, out)
    pre = out / "preprocess"
    index = load_frames_index(pre)
    assert [f.used for f in index.frames] == [True, True, True]
    assert index.clip_dim == 8 and index.dino_dim == 4 and index.feature_size == [16, 12]
    ff = load_frame_features(pre, "frame_00000")
    # index maps at full size (mask_stride 1), features at half (feature_stride 2)
    assert ff.seg["part"].shape == (24, 32) and ff.emb["part"].shape == (1, 8) and index.mask_stride == 1
    dense = ff.clip_dense("part")
    assert np.allclose(np.linalg.norm(dense[12, 16]), 1, atol=1e-2) and np.all(dense[0, 0] == 0)
    assert ff.dino.shape == (12, 16, 4)
    mask = load_object_mask(pre, "frame_00000")
    assert mask[12, 16] and not mask[0, 0]
    report = (pre / "report.md").read_text()
    assert "3 of 3 frames used" in report and "theta_d = 0.50" in report
    # a second run of the stage alone recomputes nothing
    _run(mock_registry, out, stages=["preprocess"])
    assert load_frames_index(pre).reused_from_cache == 3
    # an option change invalidates the cache
    _run(mock_registry, out, stages=["preprocess"], feature_stride=4, mask_stride=2)
    idx = load_frames_index(pre)
    assert idx.reused_from_cache == 0 and idx.feature_size == [8, 6]
    assert load_frame_features(pre, "frame_00000").seg["part"].shape == (12, 16)


def test_mask_stride_must_divide_feature_stride():
    from gautoao_core.errors import ConfigError

    data = json.loads(json.dumps(CFG))
    data["preprocess"]["mask_stride"] = 3
    with pytest.raises(ConfigError, match="mask_stride 3 must divide feature_stride 2"):
        load_config(data=data)


def test_frames_without_usable_mask_are_excluded(mock_registry, tmp_path):
    from gautoao_core.errors import GautoaoError

    # a window far from where the object is: every mask lies outside it
    with pytest.raises(GautoaoError, match="no frame has a usable object mask"):
        _run(mock_registry, tmp_path / "run", isolation={"center_E": [0, 0, 2.0], "radius_m": 0.1})
    index = load_frames_index(tmp_path / "run" / "preprocess")
    assert not any(f.used for f in index.frames)
    assert "no usable object mask" in index.frames[0].reason
    assert not (tmp_path / "run" / "preprocess" / "features" / "frame_00000.npz").exists()


def test_wrong_family_is_a_config_error(mock_registry, tmp_path):
    from gautoao_core.errors import ConfigError

    with pytest.raises(ConfigError, match="preprocess.clip.plugin"):
        _run(mock_registry, tmp_path / "run", clip={"plugin": "mock-dino"})


def test_dino_pca_projection(mock_registry, tmp_path):
    out = tmp_path / "run"
    _run(mock_registry, out, dino_pca_dim=2)
    pre = out / "preprocess"
    idx = load_frames_index(pre)
    assert idx.dino_dim == 2 and idx.dino_model_dim == 4
    with np.load(pre / "dino_pca.npz") as z:
        comps = z["components"]
    assert np.allclose(comps @ comps.T, np.eye(2), atol=1e-5)
    ff = load_frame_features(pre, "frame_00001")
    assert ff.dino.shape == (12, 16, 2)
    # the stored features are the model's features projected on the basis
    from gautoao_core.capture import read_capture
    from gautoao_core.preprocess.features import upsample_dense
    from gautoao_core.types import ImageInput

    cap = read_capture(out / "capture")
    full = mock_registry.create("feature_extractor", "mock-dino").dense(ImageInput(cap.load_rgb(1)))
    expect = upsample_dense(full, (16, 12)) @ comps.T
    assert np.allclose(ff.dino, expect, atol=2e-3)


@pytest.mark.parametrize("blas_threads", [1, 0])
def test_numpys_blas_runs_on_blas_threads_while_preprocessing(mock_registry, tmp_path, monkeypatch, blas_threads):
    """preprocess.blas_threads caps numpy's BLAS pool for the stage (0: the library's own count) and
    gives the count back after it."""
    from threadpoolctl import threadpool_info

    from gautoao_core.preprocess.stage import Preprocessor

    def blas() -> list[int]:
        return [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]

    before = blas()
    assert before, "numpy should load a BLAS library threadpoolctl can see"
    seen: list[list[int]] = []
    real = Preprocessor.run

    def spy(self, *a, **k):
        seen.append(blas())
        return real(self, *a, **k)

    monkeypatch.setattr(Preprocessor, "run", spy)
    _run(mock_registry, tmp_path / "run", blas_threads=blas_threads)
    assert seen == [[1] * len(before) if blas_threads == 1 else before]
    assert blas() == before
