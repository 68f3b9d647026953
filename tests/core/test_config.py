import textwrap

import pytest

from gautoao_core.cli import main
from gautoao_core.config import load_config, resolve, show
from gautoao_core.errors import ConfigError

MOCK_CFG = """
name: mocktest
stages: [capture]
capture:
  camera: {plugin: mock, width: 16, height: 12}
  arm: {plugin: mock}
  trajectory: {steps: 3, tilt_joint: null}
  loop: {settle_s: 0, poll_s: 0, frames_per_pose: 1}
preprocess:
  segmenter: {plugin: mock}
  clip: {plugin: mock-clip}
  dino: {plugin: mock-dino}
reconstruct:
  splatter: {plugin: mock}
query:
  part_selectors: [{plugin: mock}]
"""


@pytest.fixture
def cfg_file(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text(MOCK_CFG)
    return p


@pytest.fixture
def mock_cli(monkeypatch, mock_registry):
    # patched where _common.registry() looks it up at call time, so every command sees it
    monkeypatch.setattr("gautoao_core.registry.load_registry", lambda autoload=None: mock_registry)
    return main


def test_valid_config_resolves_plugin_options(cfg_file, mock_registry):
    cfg = resolve(load_config(cfg_file), mock_registry)
    assert cfg.capture.camera.options.width == 16
    assert cfg.capture.camera.options.fail_after is None  # default filled in


@pytest.mark.parametrize("edit, path", [
    ("capture:\n  trajectory: {steps: many}", "capture.trajectory.steps"),
    ("capture:\n  trajectory: {stepz: 3}", "capture.trajectory.stepz"),
    ("reconstruct:\n  iterations: -4", "reconstruct.iterations"),
    ("bogus_section: 1", "bogus_section"),
    # NaN and infinities (YAML .nan / .inf), which pydantic's floats would take
    ("preprocess:\n  isolation:\n    center_E: [0, .inf, 0.1]", "preprocess.isolation.center_E.1: inf is not a finite"),
    ("reconstruct:\n  fit:\n    optim:\n      lr_means: .nan", "reconstruct.fit.optim.lr_means: nan is not a finite"),
    ("capture:\n  camera:\n    plugin: sim\n    noise: -.inf", "capture.camera.noise: -inf is not a finite"),
])
def test_structural_errors_name_yaml_path(tmp_path, edit, path):
    p = tmp_path / "c.yaml"
    p.write_text(edit)
    with pytest.raises(ConfigError) as exc:
        load_config(p)
    assert path in str(exc.value)


@pytest.mark.parametrize("override, path, words", [
    ("capture.camera.width=wide", "capture.camera.width", "integer"),
    ("capture.camera.widht=3", "capture.camera.widht", "unknown key"),
    ("capture.camera.plugin=kinect", "capture.camera.plugin", "installed camera plugins: mock"),
])
def test_plugin_option_errors_name_yaml_path(cfg_file, mock_registry, override, path, words):
    with pytest.raises(ConfigError) as exc:
        resolve(load_config(cfg_file, [override]), mock_registry)
    assert path in str(exc.value) and words in str(exc.value)


@pytest.mark.parametrize("override", ["capture.camera.width=wide", "capture.camera.widht=3",
                                      "capture.camera.plugin=kinect", "capture.trajectory.steps=x"])
def test_cli_validate_exits_2_with_path_and_no_traceback(cfg_file, mock_cli, capsys, override):
    assert mock_cli(["config", "validate", str(cfg_file), "-o", override]) == 2
    err = capsys.readouterr().err
    assert override.split("=")[0] in err and "Traceback" not in err


def test_cli_validate_ok(cfg_file, mock_cli, capsys):
    assert mock_cli(["config", "validate", str(cfg_file)]) == 0
    assert "valid" in capsys.readouterr().out


def test_unreadable_and_non_mapping_configs(tmp_path):
    with pytest.raises(ConfigError, match="cannot read config"):
        load_config(tmp_path / "missing.yaml")
    (tmp_path / "list.yaml").write_text("- a\n- b\n")
    with pytest.raises(ConfigError, match="mapping"):
        load_config(tmp_path / "list.yaml")
    (tmp_path / "broken.yaml").write_text("a: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(tmp_path / "broken.yaml")


def test_overrides_parse_yaml_values(cfg_file):
    cfg = load_config(cfg_file, ["reconstruct.iterations=42", "capture.trajectory.tilt_deg=[0, 10]", "seed=7"])
    assert cfg.reconstruct.iterations == 42 and cfg.capture.trajectory.tilt_deg == [0, 10] and cfg.seed == 7
    with pytest.raises(ConfigError, match="dotted.key=value"):
        load_config(cfg_file, ["reconstruct.iterations"])


def test_show_prints_defaults_and_descriptions(cfg_file, mock_registry):
    text = show(resolve(load_config(cfg_file), mock_registry))
    assert "fail_after: null" in text  # a plugin default not in the file
    assert "# Time out on every read after this many reads" in text  # its description
    assert "# Optimisation steps of the RGB-D fit (" in text and "iterations: 1200" in text
    import yaml
    parsed = yaml.safe_load(text)  # the output is itself a loadable config
    assert parsed["capture"]["camera"]["width"] == 16


def test_cli_show(cfg_file, mock_cli, capsys):
    assert mock_cli(["config", "show", str(cfg_file)]) == 0
    assert "width: 16" in capsys.readouterr().out


def test_every_option_has_a_description():
    from gautoao_core import config as c
    from gautoao_core.acquisition import CaptureLoopOptions, TrajectoryOptions

    for model in (c.RunConfig, c.CaptureConfig, TrajectoryOptions, CaptureLoopOptions, c.PreprocessConfig,
                  c.ReconstructConfig, c.QueryConfig):
        for name, f in model.model_fields.items():
            assert f.description, f"{model.__name__}.{name} has no description"


def test_cli_run_writes_resolved_config(cfg_file, mock_cli, tmp_path, capsys):
    out = tmp_path / "run"
    assert mock_cli(["run", str(cfg_file), "--out", str(out)]) == 0
    import yaml
    saved = yaml.safe_load((out / "config.yaml").read_text())
    assert saved["capture"]["camera"] == {"plugin": "mock", "width": 16, "height": 12, "fail_after": None}
    assert (out / "capture" / "transforms.json").exists()
    assert textwrap.dedent("") == ""



def test_nan_and_infinity_in_overrides_are_refused_with_their_path():
    with pytest.raises(ConfigError, match="preprocess.theta_d: nan is not a finite number; give a finite value"):
        load_config(data={}, overrides=["preprocess.theta_d=.nan"])
