"""`gautoao bench e2e`: the demo timed per stage, on a tiny capture."""

from __future__ import annotations

import json

import pytest

from gautoao_core.benchmarks.e2e import STAGE_ORDER, CompileRecorder
from gautoao_core.cli import main


@pytest.mark.slow
def test_bench_e2e_tiny_json(tmp_path, capsys):
    out_file = tmp_path / "e2e.json"
    argv = ["bench", "e2e", "--frames", "4", "--size", "80x60", "-o", "reconstruct.iterations=20",
            "--json", str(out_file), "--out", str(tmp_path / "run")]
    assert main(argv) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec == json.loads(out_file.read_text())
    assert rec["frames_captured"] == 4 and 1 <= rec["frames_used"] <= 4
    assert rec["size"] == [80, 60] and rec["iterations"] == 20 and rec["gaussians"] > 0
    assert list(rec["stages"]) == list(STAGE_ORDER)
    for st in rec["stages"].values():
        assert st["wall_s"] > 0 and st["cpu_s"] > 0
        assert 0 <= st["compile_s"] <= st["wall_s"]
    assert sum(st["wall_s"] for st in rec["stages"].values()) <= rec["wall_s"]
    assert sum(st["cpu_s"] for st in rec["stages"].values()) <= rec["cpu_s"] + 1e-3
    parts = rec["stages"]["reconstruct"]["parts_s"]
    assert 0 < parts["fit"] <= rec["stages"]["reconstruct"]["wall_s"]
    assert sum(parts.values()) <= rec["stages"]["reconstruct"]["wall_s"]
    k = rec["kernels"]
    assert (k["cache"] == "warm") == (k["compiled"] == 0)
    assert k["compile_s"] == pytest.approx(sum(st["compile_s"] for st in rec["stages"].values()), abs=0.01)
    assert all(len(rec["load_average"][w]) == 3 and min(rec["load_average"][w]) >= 0 for w in ("start", "end"))
    th = rec["threads"]
    assert th["cpus"] >= 1 and th["torch"] >= 1 and th["numba"] >= 1 and th["torch_fit_and_lift"] == 1
    assert (tmp_path / "run" / "results").is_dir()  # the query stage wrote its answers


@pytest.mark.parametrize("flag", [["--frames", "5"], ["--size", "320by240"], ["--size", "8x8"]])
def test_bench_e2e_refuses_bad_sizes(flag, tmp_path, capsys):
    assert main(["bench", "e2e", *flag, "--out", str(tmp_path / "run")]) == 2
    assert flag[0] in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_compile_recorder_sees_a_fresh_compilation_once():
    from numba import njit

    @njit(cache=False)
    def _triple(x):
        return 3 * x

    with CompileRecorder() as rec:
        assert _triple(2) == 6
        n = len(rec.records)
        assert _triple(5) == 15  # same signature: no second compilation
    assert n == 1 and len(rec.records) == 1
    name, wall, cpu = rec.records[0]
    assert name.endswith("_triple") and wall > 0 and cpu > 0
    summary = rec.summary()
    assert summary["cache"] == "cold" and summary["compiled"] == 1
    assert list(summary["compile_s_by_function"]) == [name] and summary["compile_s"] == pytest.approx(wall, abs=1e-3)
    assert _triple(1.5) == 4.5  # after the block: no longer recorded
    assert len(rec.records) == 1
