"""The ``gautoao`` logger hierarchy: what the stages and plugins report while they work.

Every module logs through :func:`get_logger` (``log = get_logger(__name__)``): the core's modules
under ``gautoao.<package>`` (``gautoao.reconstruct.stage``), plugins under
``gautoao.plugins.<name>``. A library installs no handler (a ``NullHandler`` on ``gautoao``), so
the Python API is silent until the program configures :mod:`logging`; the CLI installs one
console handler for the length of a command (:func:`cli_logging`). Results a command exists to
print (a JSON, a table) go to stdout through ``print``; log lines go to stderr.
"""

from __future__ import annotations

import contextvars
import logging
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

ROOT = "gautoao"
#: ``-q`` / default / ``-v`` of the CLI.
LEVELS = {-1: logging.WARNING, 0: logging.INFO, 1: logging.DEBUG}

logging.getLogger(ROOT).addHandler(logging.NullHandler())

_detail: contextvars.ContextVar[bool] = contextvars.ContextVar("gautoao_log_detail", default=False)
_console: logging.Handler | None = None


def get_logger(name: str) -> logging.Logger:
    """The logger of module ``name`` (pass ``__name__``) in the ``gautoao`` hierarchy.

    ``gautoao_core.X`` -> ``gautoao.X``; a module of a package of several plugins (one named
    ``*_plugins``, as the built-in one) ``P_plugins.X`` -> ``gautoao.plugins.X``; any other package (a
    third-party plugin) ``X`` -> ``gautoao.plugins.X``; a name already under ``gautoao`` is kept.
    """
    head, _, rest = name.partition(".")
    if head == ROOT:
        return logging.getLogger(name)
    if head == "gautoao_core":
        return logging.getLogger(f"{ROOT}.{rest}" if rest else ROOT)
    if head.endswith("_plugins") and rest:  # each sub-package is one plugin: it names the logger
        return logging.getLogger(f"{ROOT}.plugins.{rest}")
    return logging.getLogger(f"{ROOT}.plugins.{name}")


def area(logger_name: str) -> str:
    """The tag a line is shown with: the stage or package (``gautoao.reconstruct.trainer`` ->
    ``reconstruct``), the plugin for ``gautoao.plugins.<name>...``, empty for ``gautoao`` itself."""
    parts = logger_name.split(".")
    if parts[0] != ROOT or len(parts) == 1:
        return "" if logger_name == ROOT else logger_name
    return parts[2] if parts[1] == "plugins" and len(parts) > 2 else parts[1]


class LineFormatter(logging.Formatter):
    """``[area] message``; a warning or error says so after the tag (``[query] warning: ...``)."""

    def format(self, record: logging.LogRecord) -> str:
        tag = area(record.name)
        text = record.getMessage()
        if record.levelno >= logging.WARNING:
            text = f"{record.levelname.lower()}: {text}"
        if record.exc_info:
            text += "\n" + self.formatException(record.exc_info)
        return f"[{tag}] {text}" if tag else text


class _Stderr(logging.Handler):
    """The console handler: writes to the current ``sys.stderr`` (which may be replaced after setup)."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            sys.stderr.write(self.format(record) + "\n")
            sys.stderr.flush()
        except Exception:  # logging's contract: a failing handler reports itself, never raises
            self.handleError(record)


class _NestedFilter(logging.Filter):
    """Drops the info lines of work nested in a command (a pipeline inside ``eval``) unless at ``-v``."""

    def __init__(self, verbose: bool) -> None:
        super().__init__()
        self.verbose = verbose

    def filter(self, record: logging.LogRecord) -> bool:
        return self.verbose or not _detail.get() or record.levelno >= logging.WARNING


@contextmanager
def cli_logging(verbosity: int = 0) -> Iterator[logging.Handler]:
    """Show ``gautoao`` log lines on stderr while the block runs: verbosity -1 (``-q``) warnings and
    errors, 0 info, 1 (``-v``) debug too. The handler and the logger's level are removed after."""
    global _console
    level = LEVELS[max(-1, min(1, verbosity))]
    logger = logging.getLogger(ROOT)
    handler = _Stderr()
    handler.setFormatter(LineFormatter())
    handler.setLevel(level)
    handler.addFilter(_NestedFilter(level <= logging.DEBUG))
    previous, outer = logger.level, _console
    logger.setLevel(min(level, logging.INFO))  # info records are made at -q too, for log files (to_file)
    logger.addHandler(handler)
    _console = handler
    try:
        yield handler
    finally:
        logger.removeHandler(handler)
        logger.setLevel(previous)
        _console = outer


def quiet() -> bool:
    """Whether the CLI was asked for warnings only (``-q``): progress bars hide then too."""
    return _console is not None and _console.level > logging.INFO


@contextmanager
def detail() -> Iterator[None]:
    """Inside the block, info lines (a pipeline a benchmark or evaluation runs for its own use) reach
    the console only at ``-v``; log files (:func:`to_file`) and the program's own handlers still get them."""
    token = _detail.set(True)
    try:
        yield
    finally:
        _detail.reset(token)


@contextmanager
def to_file(path: Path) -> Iterator[None]:
    """Write the ``gautoao`` info lines of the block to ``path`` (a batch task's ``batch.log``, replaced)."""
    logger = logging.getLogger(ROOT)
    handler = logging.FileHandler(path, mode="w", encoding="utf-8")
    handler.setFormatter(LineFormatter())
    handler.setLevel(logging.INFO)
    previous = logger.level
    if logger.getEffectiveLevel() > logging.INFO:
        logger.setLevel(logging.INFO)
    logger.addHandler(handler)
    try:
        yield
    finally:
        logger.removeHandler(handler)
        handler.close()
        logger.setLevel(previous)
