"""Progress bars for long work (tqdm), quiet when not attached to a terminal, under ``gautoao -q``
or when disabled."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable
from typing import TypeVar

from .logs import quiet

T = TypeVar("T")

#: Set GAUTOAO_NO_PROGRESS=1 to silence every progress bar (CI logs, tests).
NO_PROGRESS_ENV = "GAUTOAO_NO_PROGRESS"


def progress(items: Iterable[T], *, desc: str = "", unit: str = "it", total: int | None = None,
             disable: bool = False) -> Iterable[T]:
    """Wrap ``items`` in a tqdm bar on stderr; a plain iterator when disabled."""
    if disable or quiet() or os.environ.get(NO_PROGRESS_ENV) or not sys.stderr.isatty():
        return items
    from tqdm import tqdm

    return tqdm(items, desc=desc, unit=unit, total=total, dynamic_ncols=True, leave=False)
