"""Cache files are never trusted: one that does not read is rebuilt, with a one-line note.

A cache (the query stage's kNN graph, preprocess's per-frame entries and features, its DINO basis)
only saves work, so a damaged one (truncated by a full disk, garbage, another program's file, a
value of the wrong shape) must cost a rebuild, never a traceback. Reads go through numpy with
``allow_pickle=False``: a cache is data, and nothing in it may run code.
"""

from __future__ import annotations

import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numpy as np

from .logs import get_logger

T = TypeVar("T")
log = get_logger("gautoao.cache")

#: What numpy, scipy and json raise on a damaged or foreign file (BadZipFile is no OSError; a
#: pickled array under allow_pickle=False, bad UTF-8 and bad JSON are ValueErrors).
UNREADABLE: tuple[type[BaseException], ...] = (OSError, ValueError, KeyError, IndexError, TypeError, EOFError,
                                               zipfile.BadZipFile)


class StaleCache(ValueError):
    """Raised by a cache reader for a file that reads but does not fit (wrong shape or type)."""


def read_cache(path: Path, read: Callable[[Path], T]) -> T | None:
    """``read(path)``, or None when the file is absent or does not read (then a warning on ``gautoao.cache``).

    ``read`` returns None for a well-formed cache of other inputs (a key mismatch: no note) and
    raises any of :data:`UNREADABLE` (or :class:`StaleCache`) for a damaged one.
    """
    if not path.exists():
        return None
    try:
        return read(path)
    except UNREADABLE as exc:
        log.warning(f"cache {path} does not read ({type(exc).__name__}); rebuilding it")
        return None


def npz_arrays(path: Path, *names: str) -> dict[str, np.ndarray]:
    """The named arrays of an .npz file, read without pickle (KeyError when one is missing)."""
    # numpy leaks the file it opened when the zip does not open: hand it one we close ourselves
    with open(path, "rb") as f, np.load(f, allow_pickle=False) as z:
        return {n: z[n] for n in names}
