"""Run and capture folders: exclusive creation, what a folder may already hold, an advisory lock.

- ``new_numbered_dir(base, name)`` creates ``base/<name>-NNN`` with the first free number; the
  folder is created exclusively (``mkdir`` without ``exist_ok``), so two processes started
  together never get the same one.
- ``check_output_dir(path, allowed, what)`` refuses a path that is a file, or a non-empty folder
  holding anything but ``allowed`` entries (hidden entries aside: the lock file and the
  temporary files of an interrupted atomic write), before anything is written.
- ``folder_lock(folder)`` holds ``folder/.gautoao.lock`` with a non-blocking ``fcntl.flock`` for
  as long as the ``with`` block runs; a second process gets "FOLDER is in use by pid N". The lock
  goes with the process (a killed run leaves no stale lock); the empty file stays.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Collection, Iterator
from contextlib import contextmanager
from pathlib import Path

from .errors import FolderError

LOCK_FILE = ".gautoao.lock"

#: What the project writes at the top of a run folder: ``gautoao run`` (pipeline.py's layout),
#: ``gautoao export`` (export/) and a batch task (batch/task.py: its records and log).
RUN_ENTRIES = frozenset({"config.yaml", "run.json", "capture", "preprocess", "scene", "results", "report.html",
                         "export", "task.json", "batch.json", "batch.log", "error.txt"})
#: What the capture writer and the capture stage write into a capture folder.
CAPTURE_ENTRIES = frozenset({"images", "depth", "masks", "labels", "transforms.json", "gautoao_capture.json",
                             "labels.json", "capture_summary.json"})


def new_numbered_dir(base: Path, name: str) -> Path:
    """Create and return ``base/<name>-NNN`` (first free NNN from 001), exclusively."""
    make_dir(base)
    for k in itertools.count(1):
        path = base / f"{name}-{k:03d}"
        try:
            path.mkdir()
        except FileExistsError:
            continue  # taken, possibly a moment ago by a run started together with this one
        except OSError as exc:
            raise FolderError(f"cannot create the run folder {path}: {exc.strerror or exc}") from None
        return path
    raise AssertionError("unreachable")


def make_dir(path: Path) -> None:
    """``mkdir -p`` with a one-line FolderError instead of an OSError traceback."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise FolderError(f"{path} (or a folder above it) is a file, not a folder; choose another output folder") from None
    except OSError as exc:
        raise FolderError(f"cannot create the folder {path}: {exc.strerror or exc}") from None


def check_output_dir(path: Path, allowed: Collection[str], what: str) -> None:
    """Refuse ``path`` if it is a file or a non-empty folder that is not a ``what`` folder."""
    if path.exists() and not path.is_dir():
        raise FolderError(f"{path} is a file, not a folder; choose a new or empty folder for the {what}")
    if not path.is_dir():
        return
    try:
        foreign = sorted(e.name for e in path.iterdir() if not e.name.startswith(".") and e.name not in allowed)
    except OSError as exc:
        raise FolderError(f"cannot read the folder {path}: {exc.strerror or exc}") from None
    if foreign:
        shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
        raise FolderError(f"{path} is not empty and is not a {what} folder (it holds {shown}); choose a new or "
                          "empty folder, nothing was written")


@contextmanager
def folder_lock(folder: Path) -> Iterator[None]:
    """Hold the advisory lock of ``folder`` (which must exist) for the ``with`` block."""
    try:
        import fcntl
    except ImportError:  # not POSIX: no advisory locks, run unlocked
        yield
        return
    path = folder / LOCK_FILE
    try:  # never through a symlink: the pid written into it would overwrite the link's target
        fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o666)
    except OSError as exc:
        raise FolderError(f"cannot open the lock file {path}: {exc.strerror or exc}; remove it if it is not a "
                          "plain file") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            raise FolderError(f"{folder} is in use by pid {holder} (another gautoao run or capture); wait for it to "
                              "finish or use another folder") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)  # releases the lock
