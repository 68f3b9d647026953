"""Where numba keeps the compiled kernels: one cache per user, outside the installed package.

The numba kernels (``splat/_numba_*``, ``reconstruct/_numba_*``, ``query/_graph_kernels``,
``_dedup_kernel``) are compiled on first use and cached (``cache=True``). numba's default cache
sits in ``__pycache__`` next to the sources, which fails on a read-only install and is lost with
every fresh checkout. Importing :mod:`gautoao_core` points it at :func:`cache_dir` instead:
``$NUMBA_CACHE_DIR`` when the user sets it, else ``$XDG_CACHE_HOME/gautoao/numba`` (by default
``~/.cache/gautoao/numba``). numba keeps one sub-folder per source folder there, so installs in
different places do not collide, and it recompiles a kernel whose source file changed. Keep that
folder between CI runs to skip the compilation. When it is not writable numba falls back to its own
locations (next to the sources, then its user-wide cache). :class:`CompileRecorder` records what numba
compiles while a block runs (``gautoao bench e2e``, ``gautoao kernels``).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import Any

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


class CompileRecorder:
    """Records numba's compilations (``numba:compile`` events fire only on a cache miss) while active.

    ``records`` holds (qualified name, wall seconds, CPU seconds) of each outermost compilation;
    functions compiled inside it (inlined helpers) count towards the outer one.
    """

    def __init__(self) -> None:
        self.records: list[tuple[str, float, float]] = []
        self._stack: list[tuple[float, float]] = []
        self._listener: Any = None

    def __enter__(self) -> CompileRecorder:
        from numba.core import event

        recorder = self

        class _Listener(event.Listener):
            def on_start(self, ev: Any) -> None:
                recorder._stack.append((time.perf_counter(), time.process_time()))

            def on_end(self, ev: Any) -> None:
                t0, c0 = recorder._stack.pop()
                if not recorder._stack:
                    disp = (ev.data or {}).get("dispatcher")
                    fn = getattr(disp, "py_func", None)
                    name = f"{fn.__module__}.{fn.__qualname__}" if fn is not None else "?"
                    recorder.records.append((name, time.perf_counter() - t0, time.process_time() - c0))

        self._listener = _Listener()
        event.register("numba:compile", self._listener)
        return self

    def __exit__(self, *exc: Any) -> None:
        from numba.core import event

        event.unregister("numba:compile", self._listener)

    @property
    def seconds(self) -> float:
        return sum(r[1] for r in self.records)

    def summary(self) -> dict[str, Any]:
        by_module: dict[str, float] = {}
        by_function: dict[str, float] = {}
        for name, s, _ in self.records:
            mod = name.rsplit(".", 1)[0]
            by_module[mod] = by_module.get(mod, 0.0) + s
            by_function[name] = by_function.get(name, 0.0) + s  # a function compiled for two signatures sums
        return {"cache": "warm" if not self.records else "cold", "cache_dir": str(cache_dir()),
                "compiled": len(self.records), "compile_s": round(self.seconds, 3),
                "compile_cpu_s": round(sum(r[2] for r in self.records), 3),
                "compile_s_by_module": _rounded_desc(by_module), "compile_s_by_function": _rounded_desc(by_function)}


def _rounded_desc(d: dict[str, float]) -> dict[str, float]:
    return {k: round(v, 3) for k, v in sorted(d.items(), key=lambda kv: -kv[1])}
