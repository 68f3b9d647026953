"""Run one function over many inputs: in this process, or as Ray tasks on a cluster.

Both backends run the same :func:`attempt` around the task function, so a task behaves the same
wherever it runs: bad input (a :class:`GautoaoError`) fails at once with its one-line message, a
transient error (``OSError``: I/O, network, timeouts) is retried a bounded number of times, any
other exception fails with its type and message (the traceback travels in ``Outcome.detail``).
Ray adds its own retries when the worker process dies (``max_retries``).
"""

from __future__ import annotations

import logging
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from ..errors import GautoaoError, MissingDependencyError
from ..logs import get_logger
from .config import BatchConfig, LocalCluster

log = get_logger(__name__)
#: Errors worth retrying inside a task: the same input may succeed a moment later.
TRANSIENT: tuple[type[BaseException], ...] = (OSError,)


@dataclass
class Outcome:
    """What one task gave: its value, or a one-line error (and a traceback for a bug)."""

    ok: bool
    value: Any = None
    error: str | None = None
    detail: str | None = None
    attempts: int = 1


def _line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def attempt(fn: Callable[[Any], Any], arg: Any, retries: int = 0, backoff_s: float = 1.0) -> Outcome:
    """``fn(arg)`` as an Outcome, retrying transient errors up to ``retries`` times."""
    for k in range(retries + 1):
        try:
            return Outcome(True, fn(arg), attempts=k + 1)
        except GautoaoError as exc:  # bad input: the same input fails the same way again
            return Outcome(False, error=_line(exc), attempts=k + 1)
        except TRANSIENT as exc:
            if k == retries:
                return Outcome(False, error=f"{type(exc).__name__}: {_line(exc)} (after {k + 1} attempts)",
                               detail=traceback.format_exc(), attempts=k + 1)
            time.sleep(backoff_s * 2**k)
        except Exception as exc:  # a bug: report it, keep the other tasks going
            return Outcome(False, error=f"{type(exc).__name__}: {_line(exc)}", detail=traceback.format_exc(),
                           attempts=k + 1)
    raise AssertionError("unreachable")  # the loop always returns


class Backend(Protocol):
    """Runs ``fn`` over ``(key, arg)`` items and yields ``(key, Outcome)`` as each finishes."""

    name: str

    def map(self, fn: Callable[[Any], Any], items: Sequence[tuple[str, Any]]) -> Iterator[tuple[str, Outcome]]: ...

    def close(self) -> None: ...


class InProcess:
    """One task after another in this process (``--ray none``, or no ray installed)."""

    name = "in-process"

    def __init__(self, opts: BatchConfig) -> None:
        self.opts = opts

    def map(self, fn: Callable[[Any], Any], items: Sequence[tuple[str, Any]]) -> Iterator[tuple[str, Outcome]]:
        for key, arg in items:
            yield key, attempt(fn, arg, self.opts.retries, self.opts.retry_backoff_s)

    def close(self) -> None:
        pass


class RayBackend:
    """Each item is one Ray task with the configured resource requests, on a local or given cluster."""

    def __init__(self, opts: BatchConfig, address: str | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise MissingDependencyError("ray", "ray", "gautoao batch --ray") from None
        self.ray = ray
        self.opts = opts
        self.owned = not ray.is_initialized()  # a driver that already joined a cluster keeps it
        if self.owned:
            ray.init(**_init_kwargs(address, opts.local))
        self.name = "ray (" + (address or "local cluster") + ")"

    def map(self, fn: Callable[[Any], Any], items: Sequence[tuple[str, Any]]) -> Iterator[tuple[str, Outcome]]:
        ray, o = self.ray, self.opts
        remote = ray.remote(attempt).options(
            num_cpus=o.num_cpus, num_gpus=o.num_gpus, max_retries=o.max_retries,
            **({"memory": o.memory_mb * 2**20} if o.memory_mb else {}))
        pending = {remote.remote(fn, arg, o.retries, o.retry_backoff_s): key for key, arg in items}
        try:
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    key = pending.pop(ref)
                    try:
                        out = ray.get(ref)
                    except ray.exceptions.RayError as exc:  # the worker died more than max_retries times
                        out = Outcome(False, error=f"ray: {type(exc).__name__}: {_line(exc)}")
                    yield key, out
        finally:  # interrupted (Ctrl-C, an error in the caller): do not leave work running
            for ref in pending:
                ray.cancel(ref, force=True)

    def close(self) -> None:
        if self.owned:
            self.ray.shutdown()


def _init_kwargs(address: str | None, local: LocalCluster) -> dict[str, Any]:
    base: dict[str, Any] = {"logging_level": logging.WARNING, "log_to_driver": False}
    if address:
        return {**base, "address": address}
    return {**base, "num_cpus": local.num_cpus, "num_gpus": local.num_gpus, "include_dashboard": False,
            "object_store_memory": local.object_store_mb * 2**20}


def make_backend(ray_address: str | None, opts: BatchConfig) -> Backend:
    """``none`` -> in-process; ``None``/``local`` -> a local Ray cluster (in-process with a note when ray is
    not installed); anything else -> the Ray cluster at that address (``auto``, ``HOST:PORT``, ``ray://...``)."""
    if ray_address == "none":
        return InProcess(opts)
    local = ray_address in (None, "local")
    try:
        import ray  # noqa: F401
    except ImportError:
        if not local:
            raise MissingDependencyError("ray", "ray", f"--ray {ray_address}") from None
        log.warning("ray is not installed, so the captures run one after another in this process; "
                    "pip install 'gautoao[ray]' to spread them over a cluster")
        return InProcess(opts)
    return RayBackend(opts, None if local else ray_address)
