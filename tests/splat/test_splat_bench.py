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
    from gautoao_core.commands import bench

    assert "splat" in bench.BENCH_SUBCOMMANDS
    calls = []

    def reg(sub):
        p = sub.add_parser("toy")
        p.set_defaults(func=lambda args: calls.append(1) or 0)

    bench.add_bench_subcommand("toy", reg)
    try:
        assert main(["bench", "toy"]) == 0 and calls == [1]
    finally:
        bench.BENCH_SUBCOMMANDS.pop("toy")
    assert main(["bench"]) == 2
