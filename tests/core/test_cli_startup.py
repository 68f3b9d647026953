"""The CLI starts without the plugins and the benchmark modules: they load when a command needs them."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from gautoao_core.benchmarks import commands

_PROBE = """
import json, sys
from gautoao_core.cli import main
try:
    main({argv!r})
except SystemExit:
    pass
loaded = sorted(m for m in sys.modules if m.startswith(("gautoao_core.benchmarks.", "gautoao_plugins")))
print(json.dumps({{"registry": "gautoao_core.registry" in sys.modules, "numpy": "numpy" in sys.modules,
                  "loaded": loaded}}))
"""


def _modules_after(argv: list[str]) -> dict:
    out = subprocess.run([sys.executable, "-c", _PROBE.format(argv=argv)], capture_output=True, text=True,
                         check=True, timeout=120)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_top_level_help_loads_no_plugin_and_no_numpy():
    seen = _modules_after(["--help"])
    assert seen == {"registry": False, "numpy": False, "loaded": []}


def test_bench_help_lists_plugins_benchmarks_without_importing_any_benchmark_module():
    seen = _modules_after(["bench", "--help"])
    assert seen["registry"]  # the plugins' benchmarks are listed too
    assert [m for m in seen["loaded"] if m.startswith("gautoao_core.benchmarks.") or m.endswith(".benchmark")] == []


def test_a_benchmark_imports_only_its_own_module_when_parsed():
    seen = _modules_after(["bench", "e2e", "--help"])
    assert [m for m in seen["loaded"] if m.startswith("gautoao_core.benchmarks.")] == ["gautoao_core.benchmarks.e2e"]


@pytest.mark.parametrize("spec", commands(), ids=lambda c: c.name)
def test_every_core_benchmark_says_what_it_measures_and_parses(spec, capsys):
    from gautoao_core.cli import main

    assert spec.group == "bench" and "gautoao_core.benchmarks" not in spec.help and len(spec.help) > 30
    with pytest.raises(SystemExit) as exit_:
        main(["bench", spec.name, "--help"])  # imports its module: a wrong target fails here
    assert exit_.value.code == 0 and spec.name in capsys.readouterr().out


def test_every_benchmark_module_is_listed():
    from pathlib import Path

    import gautoao_core.benchmarks as pkg

    modules = {p.stem for p in Path(pkg.__file__).parent.glob("*.py") if not p.stem.startswith("_")}
    assert modules - {c.name for c in commands()} == {"confidence"}  # gautoao confidence's records, no bench
