"""``with log_lines() as lines:``: the messages the ``gautoao`` loggers emit inside the block (any
fixture scope, unlike pytest's function-scoped ``caplog``)."""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager


class _Collect(logging.Handler):
    def __init__(self, into: list[str]) -> None:
        super().__init__(logging.DEBUG)
        self.into = into

    def emit(self, record: logging.LogRecord) -> None:
        self.into.append(record.getMessage())


@contextmanager
def log_lines(level: int = logging.INFO) -> Iterator[list[str]]:
    logger = logging.getLogger("gautoao")
    lines: list[str] = []
    handler = _Collect(lines)
    handler.setLevel(level)
    previous = logger.level
    logger.setLevel(level)
    logger.addHandler(handler)
    try:
        yield lines
    finally:
        logger.removeHandler(handler)
        logger.setLevel(previous)
