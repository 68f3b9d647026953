"""The README's two set-up commands, and .ci/run running the README's test command verbatim."""

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def _commands():
    text = (REPO / "README.md").read_text()
    section = text.split("## Set-up on a fresh machine", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```bash\n(.+?)\n```", section, re.S)


def test_readme_has_exactly_two_setup_commands():
    cmds = _commands()
    assert len(cmds) == 2 and all("\n" not in c for c in cmds)
    assert cmds[0].endswith("gautoao demo")
    assert cmds[1].endswith("python -m pytest -q")
    for c in cmds:
        assert "apt-get install" in c and "libusb-1.0-0" in c


def test_ci_runs_the_readme_test_command():
    ci = (REPO / ".ci" / "run").read_text().splitlines()
    assert _commands()[1] in ci


def test_readme_commands_exist_in_cli():
    from gautoao_core.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    text = (REPO / "README.md").read_text()
    for name in re.findall(r"`gautoao ([a-z-]+)", text):
        assert name in sub.choices, f"README mentions 'gautoao {name}' which the CLI lacks"
