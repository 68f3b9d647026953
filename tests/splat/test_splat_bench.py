"""`gautoao bench splat --quick --json` runs end to end and reports the documented row keys."""

from __future__ import annotations

import json

from gautoao_core.cli import main

KEYS = {"backend", "n", "width", "height", "channels", "fwd_ms", "fwd_bwd_ms", "peak_mb", "ratio_fwd_bwd"}


def test_bench_splat_quick_json(capsys):
    assert main(["bench", "splat", "--quick", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert {r["backend"] for r in rows} >= {"torch-ref", "cpu"}
    for r in rows:
        assert KEYS <= set(r)
        assert r["fwd_ms"] > 0 and r["fwd_bwd_ms"] >= 0 and r["peak_mb"] >= 0
        if r["backend"] == "torch-ref":
            assert r["ratio_fwd_bwd"] == 1.0
    assert {(r["n"], r["width"], r["channels"]) for r in rows} == {(2000, 64, 4), (2000, 64, 16)}


def test_bench_is_a_group_of_subcommands(capsys):
    from gautoao_core.benchmarks import commands

    assert "splat" in [c.name for c in commands()]  # the core's benchmarks, registered as plugins' are
    assert main(["bench"]) == 2
