"""Tiny synthetic captures (analytic spheres, see gautoao_core.reconstruct.synthetic) built once."""

from __future__ import annotations

from pathlib import Path

import pytest
from log_capture import log_lines

W, H, N_FRAMES = 48, 36, 10


@pytest.fixture(scope="session")
def registry():
    from gautoao_core.registry import load_registry

    return load_registry()


@pytest.fixture(scope="session")
def splatter(registry):
    # One numba thread: the test suite may run beside other work on 2 cores.
    return registry.create("splatter", "cpu", {"threads": 1})


@pytest.fixture(scope="session")
def tiny_capture(tmp_path_factory) -> Path:
    from gautoao_core.reconstruct.synthetic import write_synthetic_capture

    return write_synthetic_capture(tmp_path_factory.mktemp("cap") / "capture", N_FRAMES, W, H)


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory, tiny_capture) -> Path:
    """A run folder with the capture's preprocess output (frame 3 marked unused)."""
    from gautoao_core.reconstruct.synthetic import write_synthetic_preprocess

    run = tmp_path_factory.mktemp("run")
    write_synthetic_preprocess(tiny_capture, run / "preprocess", stride=2, dino_dim=16, unused=(3,))
    return run


@pytest.fixture(scope="session")
def tiny_views(tiny_capture):
    from gautoao_core.capture import read_capture
    from gautoao_core.reconstruct.data import load_views

    cap = read_capture(tiny_capture)
    return load_views(cap, list(range(len(cap))))


@pytest.fixture(scope="session")
def built_scene(tiny_run, tiny_capture, registry):
    """The reconstruct stage through the pipeline (both lifting modes), 80 fit steps."""
    from gautoao_core.config import load_config
    from gautoao_core.pipeline import run_pipeline

    cfg = load_config(data={"stages": ["reconstruct"], "capture": {"input": str(tiny_capture)},
                            "reconstruct": {"iterations": 80, "splatter": {"plugin": "cpu", "threads": 1}, "fit": {"checkpoint_every": 40},
                                            "lift": {"mode": "both", "ae_iterations": 150, "latent_iterations": 120}}})
    with log_lines() as logs:
        ctx = run_pipeline(cfg, registry, tiny_run)
    return ctx, logs
