"""Bad config and calibration inputs: exit 2 with a one-line message, and `config validate` refuses
what `run` would refuse."""

from __future__ import annotations

import json

import pytest


def _both(cli, capsys, tmp_path, cfg_path, *over: str) -> list[str]:
    """stderr of `config validate` and of `run` on the same input, each required to exit 2 in one line."""
    errs = []
    for argv in (["config", "validate", str(cfg_path)], ["run", str(cfg_path), "--out", str(tmp_path / "run")]):
        args = [*argv, *(a for o in over for a in ("-o", o))]
        assert cli(args) == 2, args
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("gautoao: error: "), err
        errs.append(err)
    assert not (tmp_path / "run").exists()  # refused before the run folder was made
    return errs


@pytest.mark.parametrize("value", ['"garbage"', "[[1, 0], [0, 1]]", "[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], "
                                   "[0, 0, 0, NaN]]", '{"rows": 4}', "[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], "
                                   '[0, 0, 0, "one"]]'])
def test_a_calibration_file_with_a_bad_T_W_C(cli, capsys, tmp_path, cfg, value):
    cal = tmp_path / "calibration.json"
    cal.write_text('{"T_W_C": ' + value + "}")
    for err in _both(cli, capsys, tmp_path, cfg, f"capture.T_W_C_file={cal}"):
        assert "capture.T_W_C_file" in err and "calibration.json" in err and "not a rigid 4x4" in err


@pytest.mark.parametrize("content", [b"\x00\x01\x02\xff\xfe binary", b"\x89PNG\r\n\x1a\n\x00\x00"])
def test_a_binary_file_given_as_config(cli, capsys, tmp_path, content):
    p = tmp_path / "c.yaml"
    p.write_bytes(content)
    for err in _both(cli, capsys, tmp_path, p):
        assert "c.yaml" in err and ("not a text file" in err or "not valid YAML" in err)


@pytest.mark.parametrize("over, words", [
    ("seed=-5", "seed: Input should be greater than or equal to 0"),
    ("seed=18446744073709551616", "seed: Input should be less than"),
    ("name=../../elsewhere", "name: Value error, must be a plain folder name"),
    ("capture.T_W_C=[[1,0,0],[0,1,0],[0,0,1]]", "capture.T_W_C: Value error, expected a 4x4 matrix"),
    ("capture.T_W_C=[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,.inf]]", "capture.T_W_C.3.3: inf is not a finite number"),
])
def test_validate_checks_what_run_checks(cli, capsys, tmp_path, cfg, over, words):
    for err in _both(cli, capsys, tmp_path, cfg, over):
        assert words in err


def test_a_missing_calibration_file_fails_validate_like_run(cli, capsys, tmp_path, cfg):
    for err in _both(cli, capsys, tmp_path, cfg, f"capture.T_W_C_file={tmp_path / 'nowhere.json'}"):
        assert "does not exist; run `gautoao calibrate` first" in err


def test_a_good_calibration_file_validates_and_runs(cli, capsys, tmp_path, cfg):
    cal = tmp_path / "calibration.json"
    T = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -0.5], [0, 0, 0, 1]]
    cal.write_text(json.dumps({"T_W_C": T}))
    assert cli(["config", "validate", str(cfg), "-o", f"capture.T_W_C_file={cal}"]) == 0
    assert cli(["run", str(cfg), "--out", str(tmp_path / "run"), "-o", f"capture.T_W_C_file={cal}"]) == 0
    side = json.loads((tmp_path / "run" / "capture" / "gautoao_capture.json").read_text())
    assert side["T_W_C"] == T and side["sources"]["T_W_C_from"] == str(cal)


def test_a_damaged_run_json_is_replaced(cli, tmp_path, cfg):
    out = tmp_path / "run"
    out.mkdir()
    (out / "run.json").write_text('["not", "timings"')
    assert cli(["run", str(cfg), "--out", str(out)]) == 0
    assert set(json.loads((out / "run.json").read_text())["timings_s"]) == {"capture"}
