"""gautoao_core.logs: the logger hierarchy, the CLI's console handler, -v / -q, log files."""

from __future__ import annotations

import logging
import subprocess
import sys

import pytest

from gautoao_core import logs
from gautoao_core.cli import build_parser
from gautoao_core.logs import cli_logging, detail, get_logger, to_file
from gautoao_core.progress import progress


@pytest.mark.parametrize("module, name", [
    ("gautoao_core.reconstruct.trainer", "gautoao.reconstruct.trainer"),
    ("gautoao_core", "gautoao"),
    ("gautoao_plugins.ur_rtde.arm", "gautoao.plugins.ur_rtde.arm"),
    ("acme_plugins.gripper.camera", "gautoao.plugins.gripper.camera"),  # a package of several plugins
    ("acme_gripper.camera", "gautoao.plugins.acme_gripper.camera"),  # a third-party plugin's module
    ("gautoao.eval", "gautoao.eval"),
])
def test_module_names_map_into_the_gautoao_hierarchy(module, name):
    assert get_logger(module).name == name


@pytest.mark.parametrize("module", ["gautoao_plugins.sim.camera", "acme_gripper"])
def test_a_plugin_logger_is_a_child_of_gautoao(module, caplog):
    logger = get_logger(module)
    assert logger.name.startswith("gautoao.plugins.")
    with caplog.at_level(logging.INFO, logger="gautoao"):  # the level set on gautoao governs the plugin's
        logger.info("from the plugin")
        logger.debug("below the level")
    assert [(r.name, r.getMessage()) for r in caplog.records] == [(logger.name, "from the plugin")]


@pytest.mark.parametrize("name, tag", [
    ("gautoao.reconstruct.trainer", "reconstruct"), ("gautoao.query", "query"),
    ("gautoao.plugins.ur_rtde.arm", "ur_rtde"), ("gautoao.plugins", "plugins"), ("gautoao", ""),
])
def test_the_tag_is_the_stage_or_the_plugin(name, tag):
    assert logs.area(name) == tag


def _line(name: str, level: int, msg: str) -> str:
    rec = logging.LogRecord(name, level, __file__, 1, msg, None, None)
    return logs.LineFormatter().format(rec)


def test_lines_read_as_the_users_know_them():
    assert _line("gautoao.reconstruct.stage", logging.INFO, "init: 10 Gaussians") == "[reconstruct] init: 10 Gaussians"
    assert _line("gautoao.cache", logging.WARNING, "x does not read") == "[cache] warning: x does not read"
    assert _line("gautoao", logging.ERROR, "broken") == "error: broken"


def test_the_library_prints_nothing_until_the_program_configures_logging():
    code = ("import logging; from gautoao_core.logs import get_logger; "
            "get_logger('gautoao_core.query.stage').warning('library warning'); "
            "get_logger('acme_gripper').error('plugin error'); "
            "logging.basicConfig(level=logging.INFO, format='%(name)s|%(message)s'); "
            "get_logger('gautoao_core.query.stage').info('now configured')")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "" and proc.stderr == "gautoao.query.stage|now configured\n"


@pytest.mark.parametrize("verbosity, shown", [
    (-1, ["[query] warning: w"]),
    (0, ["[query] i", "[query] warning: w"]),
    (1, ["[query] d", "[query] i", "[query] warning: w"]),
])
def test_cli_verbosity_picks_the_lines_on_stderr(capsys, verbosity, shown):
    log = get_logger("gautoao_core.query.stage")
    with cli_logging(verbosity):
        log.debug("d")
        log.info("i")
        log.warning("w")
    out, err = capsys.readouterr()
    assert out == "" and err.splitlines() == shown


def test_the_console_handler_goes_with_its_block(capsys):
    root = logging.getLogger("gautoao")
    before = (list(root.handlers), root.level)
    with cli_logging(1):
        assert root.level == logging.DEBUG and len(root.handlers) == len(before[0]) + 1
    assert (list(root.handlers), root.level) == before and not logs.quiet()
    get_logger("gautoao_core.query").warning("after the command")
    assert capsys.readouterr().err == ""


def test_nested_work_shows_on_the_console_only_at_v(capsys, tmp_path):
    log = get_logger("gautoao_core.preprocess.stage")
    for verbosity, want in ((0, ["[eval] outer", "[preprocess] warning: w"]),
                            (1, ["[eval] outer", "[preprocess] inner", "[preprocess] warning: w"])):
        with cli_logging(verbosity):
            get_logger("gautoao.eval").info("outer")
            with detail():
                log.info("inner")
                log.warning("w")
        assert capsys.readouterr().err.splitlines() == want


def test_a_log_file_gets_the_info_lines_even_under_q(capsys, tmp_path):
    path = tmp_path / "batch.log"
    path.write_text("an earlier run\n")
    log = get_logger("gautoao_core.reconstruct.stage")
    with cli_logging(-1), to_file(path), detail():
        log.info("init: 3 Gaussians")
        log.debug("not at info")
    assert path.read_text() == "[reconstruct] init: 3 Gaussians\n"
    assert capsys.readouterr().err == ""


def test_a_log_file_records_in_a_process_without_logging_configured(tmp_path):
    root = logging.getLogger("gautoao")
    level = root.level
    with to_file(tmp_path / "t.log"):
        get_logger("gautoao_core.batch.task").info("in a worker")
    assert (tmp_path / "t.log").read_text() == "[batch] in a worker\n" and root.level == level


def test_q_hides_the_progress_bars(monkeypatch):
    monkeypatch.delenv("GAUTOAO_NO_PROGRESS", raising=False)
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    items = [1, 2]
    with cli_logging(-1):
        assert progress(items) is items
    with cli_logging(0):
        bar = progress(items, desc="t")
        assert bar is not items and list(bar) == items


@pytest.mark.parametrize("argv, verbosity", [
    (["plugins"], 0), (["-q", "plugins"], -1), (["plugins", "-v"], 1), (["--verbose", "run", "x.yaml"], 1),
    (["bench", "splat", "--quiet"], -1),
])
def test_v_and_q_are_taken_before_or_after_the_command(argv, verbosity):
    assert build_parser().parse_args(argv).verbosity == verbosity


def test_v_and_q_exclude_each_other(capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["-v", "-q", "plugins"])
    assert exc.value.code == 2 and "not allowed with" in capsys.readouterr().err
