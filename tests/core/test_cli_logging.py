"""What a person sees: the stages' lines on stderr at the default verbosity, none under -q, debug
lines under -v, the command's result on stdout; the Python API prints nothing."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import yaml

#: The mock capture config of tests/core/conftest.py plus the mock preprocess (milliseconds).
PREPROCESS = {"segmenter": {"plugin": "mock"}, "clip": {"plugin": "mock-clip"}, "dino": {"plugin": "mock-dino"},
              "isolation": {"center_E": [0, 0, 0], "radius_m": 0.3}}
TESTS = Path(__file__).resolve().parents[1]


def _config(cfg: Path) -> Path:
    data = yaml.safe_load(cfg.read_text())
    data["stages"] = ["capture", "preprocess"]
    data["preprocess"] = PREPROCESS
    cfg.write_text(yaml.safe_dump(data))
    return cfg


def test_the_stage_lines_users_rely_on_go_to_stderr(cli, cfg, tmp_path, capsys):
    run = tmp_path / "run"
    assert cli(["run", str(_config(cfg)), "--out", str(run)]) == 0
    out, err = capsys.readouterr()
    assert out == f"run folder: {run}\n"  # the command's result, alone on stdout
    lines = err.splitlines()
    for want in ("[capture] ...", "[preprocess] ..."):
        assert want in lines
    assert any(ln.startswith("[capture] done in ") and ln.endswith(" s") for ln in lines)
    assert f"[capture] capture: 2 frames in {run / 'capture'} (2 new, 2 poses planned)" in lines
    assert any(ln.startswith("[preprocess] 2/2 frames usable (0 from cache); report: ") for ln in lines)
    assert not any(ln.startswith("[pipeline]") for ln in lines)  # debug lines only at -v


def test_q_keeps_only_the_result(cli, cfg, tmp_path, capsys):
    run = tmp_path / "run"
    assert cli(["run", str(_config(cfg)), "--out", str(run), "-q"]) == 0
    out, err = capsys.readouterr()
    assert out == f"run folder: {run}\n" and err == ""


def test_q_still_shows_warnings(cli, cfg, tmp_path, capsys):
    run = tmp_path / "run"
    config = _config(cfg)
    assert cli(["-q", "run", str(config), "--out", str(run)]) == 0
    damaged = run / "preprocess" / "frames" / "frame_00000.json"
    damaged.write_bytes(b"{ not json")
    capsys.readouterr()
    data = yaml.safe_load(config.read_text())
    data["stages"] = ["preprocess"]
    config.write_text(yaml.safe_dump(data))
    assert cli(["-q", "run", str(config), "--out", str(run)]) == 0
    err = capsys.readouterr().err
    assert err == f"[cache] warning: cache {damaged} does not read (JSONDecodeError); rebuilding it\n"


def test_v_adds_the_debug_lines(cli, cfg, tmp_path, capsys):
    run = tmp_path / "run"
    assert cli(["-v", "run", str(_config(cfg)), "--out", str(run)]) == 0
    lines = capsys.readouterr().err.splitlines()
    assert f"[pipeline] run folder {run}: stages capture, preprocess, resolved config in config.yaml" in lines
    assert "[pipeline] run.json records preprocess" in lines and "[preprocess] ..." in lines


def test_a_second_run_logs_its_cache_hits_at_v(cli, cfg, tmp_path, capsys):
    run, config = tmp_path / "run", _config(cfg)
    assert cli(["run", str(config), "--out", str(run), "-q"]) == 0
    data = yaml.safe_load(config.read_text())
    data["stages"] = ["preprocess"]
    config.write_text(yaml.safe_dump(data))
    assert cli(["run", str(config), "--out", str(run), "-v"]) == 0
    lines = capsys.readouterr().err.splitlines()
    assert "[preprocess] frame_00000: from the cache" in lines
    assert any(ln.startswith("[preprocess] 2/2 frames usable (2 from cache)") for ln in lines)


def test_the_python_api_prints_nothing(mock_registry, cfg, tmp_path, capfd):
    from gautoao_core.api import run

    ctx = run(_config(cfg), tmp_path / "run", registry=mock_registry)
    assert ctx.timings.keys() == {"capture", "preprocess"}
    assert capfd.readouterr() == ("", "")


def test_the_python_api_is_silent_in_a_fresh_process_until_logging_is_configured(cfg, tmp_path):
    config = _config(cfg)
    code = textwrap.dedent(f"""
        import logging, sys
        sys.path.insert(0, {str(TESTS)!r})
        import mock_plugins
        from gautoao_core import run
        from gautoao_core.registry import Registry

        reg = Registry()
        reg.register_plugin(mock_plugins, distribution="gautoao-tests")
        run({str(config)!r}, {str(tmp_path / "quiet")!r}, registry=reg)
        print("--", file=sys.stderr)
        logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
        run({str(config)!r}, {str(tmp_path / "told")!r}, registry=reg)
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    quiet, told = proc.stderr.split("--\n")
    assert proc.stdout == "" and quiet == ""
    assert "gautoao.capture: ...\n" in told and "gautoao.preprocess.stage: 2/2 frames usable" in told
    assert (tmp_path / "quiet" / "run.json").is_file()
