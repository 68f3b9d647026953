"""Where numba keeps the compiled kernels: one cache per user, outside the installed package.

The numba kernels (``splat/_numba_*``, ``reconstruct/_numba_*``, ``query/_graph_kernels``,
``_dedup_kernel``) are compiled on first use and cached (``cache=True``). numba's default cache
sits in ``__pycache__`` next to the sources, which fails on a read-only install and is lost with
every fresh checkout. Importing :mod:`gautoao_core` points it at :func:`cache_dir` instead:
``$NUMBA_CACHE_DIR`` when the user sets it, else ``$XDG_CACHE_HOME/gautoao/numba`` (by default
``~/.cache/gautoao/numba``). numba keeps one sub-folder per source folder there, so installs in
different places do not collide, and it recompiles a kernel whose source file changed. Keep that
folder between CI runs to skip the compilation. When it is not writable numba falls back to its own
locations (next to the sources, then its user-wide cache).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

ENV = "NUMBA_CACHE_DIR"


def cache_dir() -> Path:
    """The folder numba caches the kernels in (see the module docstring for the order)."""
    if os.environ.get(ENV):
        return Path(os.environ[ENV])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "gautoao" / "numba"


def configure() -> Path:
    """Point numba's cache at :func:`cache_dir` unless ``NUMBA_CACHE_DIR`` is already set.

    Sets the environment variable (read when numba is imported, and inherited by worker processes
    such as Ray's) and, if numba is already imported, its live config. Imports nothing heavy.
    """
    path = cache_dir()
    if not os.environ.get(ENV):
        os.environ[ENV] = str(path)
        numba = sys.modules.get("numba")
        if numba is not None:
            numba.config.CACHE_DIR = str(path)
    return path
