"""Building blocks of the fuzz suite: JSON edits, file damage, a sandbox and the CLI property.

A mutation is plain data (a tuple) drawn by hypothesis, so a failing example prints as the list of
edits that made it and shrinks to the smallest one; ``apply_json_edit`` and ``apply_file_damage``
perform them on a sandbox copy.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import shutil
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from hypothesis import HealthCheck, Phase, event, settings
from hypothesis import strategies as st

from gautoao_core.capture import encode_png

#: 3 frames of 32x24 from the simulated bouquet: preprocess takes well under a second.
CAPTURE = {
    "camera": {"plugin": "sim", "world": "demo", "object": "sunflowers", "width": 32, "height": 24},
    "arm": {"plugin": "sim", "world": "demo"},
    "trajectory": {"wrist_start_deg": -40.0, "wrist_stop_deg": 40.0, "steps": 3, "tilt_joint": None},
    "loop": {"settle_s": 0.0, "poll_s": 0.0, "frames_per_pose": 1},
}
PREPROCESS = {"segmenter": {"plugin": "sim-sam"}, "clip": {"plugin": "sim-clip"}, "dino": {"plugin": "sim-dino"}}


def preprocess_config(capture_dir: Path) -> dict[str, Any]:
    """A config that preprocesses ``capture_dir`` (the fastest stage that reads every frame)."""
    return {"name": "fuzz", "stages": ["preprocess"], "capture": {"input": str(capture_dir)},
            "preprocess": PREPROCESS}

#: Shared by every fuzz test: reproducible in CI, no example database written into the tree.
FUZZ_SETTINGS = dict(deadline=None, derandomize=True, database=None, print_blob=False,
                     phases=[Phase.explicit, Phase.generate, Phase.shrink],  # explain: minutes, little gain
                     suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

OUTSIDE = "@OUTSIDE@"  # replaced by the absolute path of a decoy file outside the folder under test

#: Strings that name files: escapes from the folder, absolute paths, folders, names of other frames.
PATH_STRINGS = st.sampled_from([OUTSIDE, "../outside/secret.png", "images/../../outside/secret.png", "",
                                "images/", "images/frame_00000.png", "depth/frame_00000.png", "nowhere.png",
                                "/dev/null", "images/frame_99999.png", "labels.json", "."])

SCALARS = (st.none() | st.booleans() | st.integers(-(2**40), 2**40) | st.integers(-3, 70)
           | st.floats(allow_nan=True, allow_infinity=True) | st.floats(-2, 2) | st.text(max_size=6) | PATH_STRINGS)

JSON_VALUES = st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=4)
                           | st.dictionaries(st.text(max_size=5), inner, max_size=3), max_leaves=8)

#: Values that stay small, so that an accepted config still runs in a second.
SMALL = (st.none() | st.booleans() | st.integers(-3, 40) | st.floats(-3, 3) | st.sampled_from([float("nan"),
         float("inf"), -1e9]) | st.text(max_size=4) | PATH_STRINGS | st.lists(st.integers(-2, 40), max_size=3))


def like(value: Any) -> st.SearchStrategy[Any]:
    """Small values mostly of ``value``'s own type and size (so that many pass validation and run),
    sometimes edge values of that type, sometimes anything."""
    if isinstance(value, bool):
        near: st.SearchStrategy[Any] = st.booleans()
        edge: st.SearchStrategy[Any] = st.booleans()
    elif isinstance(value, int):
        near = st.integers(0, max(2 * value, 4))
        edge = st.integers(-3, 40)
    elif isinstance(value, float):
        # an earlier edit may have left nan or inf here: no bound of its own then
        near = st.floats(0, max(2 * abs(value), 1.0) if math.isfinite(value) else 1.0)
        edge = st.sampled_from([0.0, -1.0, 1e9, float("nan"), float("inf")])
    elif isinstance(value, str):
        near = st.just(value)
        edge = st.text(max_size=6) | PATH_STRINGS
    elif isinstance(value, list) and value:
        near = st.lists(like(value[0]), min_size=len(value), max_size=len(value))
        edge = st.lists(like(value[0]), max_size=len(value) + 1)
    else:
        near = edge = SMALL
    return st.one_of(near, near, edge, SMALL)


# ----------------------------------------------------------------------------- JSON edits
def json_paths(doc: Any, limit_depth: int = 6) -> list[tuple[Any, ...]]:
    """Every path (keys and indices) into ``doc``, the root included."""
    out: list[tuple[Any, ...]] = [()]

    def walk(node: Any, path: tuple[Any, ...]) -> None:
        if len(path) >= limit_depth:
            return
        items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
        for k, v in items:
            out.append((*path, k))
            walk(v, (*path, k))

    walk(doc, ())
    return out


def _children(node: Any) -> list[Any]:
    return list(node) if isinstance(node, dict) else list(range(len(node))) if isinstance(node, list) else []


@st.composite
def json_path(draw: st.DrawFn, doc: Any) -> tuple[Any, ...]:
    """A path into ``doc`` by a random walk from the root: every key of every level is reachable and
    shallow keys (``k1``, ``depth_scale``, a frame's ``file_path``) come up as often as deep ones."""
    path: list[Any] = []
    node = doc
    while _children(node) and (not path and draw(st.integers(0, 15)) or path and draw(st.integers(0, 1))):
        key = draw(st.sampled_from(_children(node)))
        path.append(key)
        node = node[key]
    return tuple(path)


def json_edit(doc: Any) -> st.SearchStrategy[tuple[Any, ...]]:
    """One edit of ``doc``: ("replace"|"delete"|"duplicate"|"wrap"|"stringify", path, value)."""
    return st.tuples(st.sampled_from(["replace", "replace", "replace", "delete", "duplicate", "wrap", "stringify"]),
                     json_path(doc), JSON_VALUES)


def apply_json_edit(doc: Any, edit: tuple[Any, ...]) -> Any:
    """``doc`` with the edit applied (a deep copy; an edit that no longer fits is a no-op)."""
    op, path, value = edit
    doc = json.loads(json.dumps(doc))
    if not path:
        return {"replace": value, "delete": {}, "duplicate": [doc, doc], "wrap": [doc], "stringify": json.dumps(doc)}[op]
    parent = doc
    try:
        for k in path[:-1]:
            parent = parent[k]
        old = parent[path[-1]]
    except (KeyError, IndexError, TypeError):
        return doc
    key = path[-1]
    if op == "delete":
        del parent[key]
    elif op == "duplicate" and isinstance(parent, list):
        parent.insert(key, json.loads(json.dumps(old)))
    elif op == "wrap":
        parent[key] = [old]
    elif op == "stringify":
        parent[key] = json.dumps(old)
    else:
        parent[key] = value
    return doc


def _substitute(value: Any, outside: str) -> Any:
    if isinstance(value, str):
        return value.replace(OUTSIDE, outside)
    if isinstance(value, list):
        return [_substitute(v, outside) for v in value]
    if isinstance(value, dict):
        return {k: _substitute(v, outside) for k, v in value.items()}
    return value


# ----------------------------------------------------------------------------- file damage
PNG_SHAPES = [(24, 32), (24, 32, 3), (24, 32, 4), (12, 16, 3), (12, 16), (1, 1), (48, 64, 3)]


def file_damage(files: Sequence[str]) -> st.SearchStrategy[tuple[Any, ...]]:
    """One damage of one file: delete, truncate, garbage, another PNG (size, channels, bit depth),
    a symlink to a decoy outside, a dangling symlink, a folder in its place."""
    return st.tuples(st.sampled_from(list(files)),
                     st.sampled_from(["delete", "truncate", "garbage", "png", "symlink_outside", "dangling", "folder"]),
                     st.integers(0, 400), st.sampled_from(PNG_SHAPES), st.sampled_from(["uint8", "uint16"]))


def apply_file_damage(root: Path, damage: tuple[Any, ...], outside: Path) -> None:
    rel, op, n, shape, dtype = damage
    path = root / rel
    if not path.exists() and not path.is_symlink():
        return
    data = path.read_bytes() if path.is_file() else b""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink()
    if op == "truncate":
        path.write_bytes(data[: n % max(len(data), 1)])
    elif op == "garbage":
        path.write_bytes(bytes((n * 37 + i * 11) % 256 for i in range(n)))
    elif op == "png":
        path.write_bytes(_png((np.arange(int(np.prod(shape))).reshape(shape) * 997 % 60000).astype(dtype)))
    elif op == "symlink_outside":
        path.symlink_to(outside)
    elif op == "dangling":
        path.symlink_to(root / "no-such-target")
    elif op == "folder":
        path.mkdir()


def _png(img: np.ndarray) -> bytes:
    """PNG bytes of any layout (``encode_png`` writes only the capture's own: no 4 channels, no
    16-bit colour)."""
    import cv2

    ok, buf = cv2.imencode(".png", img)
    assert ok
    return buf.tobytes()


# ----------------------------------------------------------------------------- sandbox and property
def snapshot(root: Path, skip: Path | None = None) -> dict[str, tuple[str, bytes]]:
    """Every entry under ``root`` except ``skip``: (kind, content) where kind is file/link/dir."""
    out: dict[str, tuple[str, bytes]] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        d = Path(dirpath)
        if skip is not None and (d == skip or skip in d.parents):
            dirnames[:] = []
            continue
        for name in dirnames + filenames:
            p = d / name
            if skip is not None and p == skip:
                continue
            key = str(p.relative_to(root))
            if p.is_symlink():
                out[key] = ("link", os.readlink(p).encode())
            elif p.is_dir():
                out[key] = ("dir", b"")
            else:
                out[key] = ("file", p.read_bytes())
    return out


def make_outside(root: Path) -> Path:
    """A decoy image outside the folder under test (reading it is allowed, changing it is not)."""
    decoy = root / "outside" / "secret.png"
    decoy.parent.mkdir(parents=True)
    decoy.write_bytes(encode_png(np.full((24, 32, 3), 7, np.uint8)))
    return decoy


def write_json_edits(folder: Path, name: str, edits: Sequence[tuple[Any, ...]], outside: Path) -> None:
    path = folder / name
    if not path.is_file():
        return
    try:
        doc = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError):
        return  # damaged by a file edit already
    for e in edits:
        doc = apply_json_edit(doc, e)
    path.write_text(json.dumps(_substitute(doc, str(outside))))


def write_config(path: Path, doc: Any, outside: Path) -> None:
    path.write_text(yaml.safe_dump(_substitute(doc, str(outside)), sort_keys=False))


@contextlib.contextmanager
def quiet() -> Iterator[io.StringIO]:
    """Swallow stdout/stderr of an in-process CLI call; yields the captured stderr."""
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        yield err


def cli_exit(argv: Sequence[str]) -> tuple[int, str]:
    """Run ``gautoao ARGV`` in-process: (exit code, stderr). An uncaught exception propagates (the bug)."""
    from gautoao_core.cli import main

    with quiet() as err:
        try:
            rc = main(list(argv))
        except SystemExit as exc:  # argparse usage errors
            rc = exc.code if isinstance(exc.code, int) else 2
    return rc, err.getvalue()


def check_property(argv: Sequence[str], sandbox: Path, run_dir: Path | None) -> tuple[int, str]:
    """The suite's property: exit 0 or 2, and nothing under ``sandbox`` outside ``run_dir`` changed."""
    before = snapshot(sandbox, skip=run_dir)
    rc, err = cli_exit(argv)
    assert rc in (0, 2), f"exit {rc}: {err[-2000:]}"
    event(f"exit {rc}")  # the mix of accepted and refused inputs (--hypothesis-show-statistics)
    after = snapshot(sandbox, skip=run_dir)
    changed = sorted(k for k in before.keys() | after.keys() if before.get(k) != after.get(k))
    assert not changed, f"changed outside the run folder: {changed[:5]}"
    return rc, err


def fuzz_settings(max_examples: int) -> Any:
    return settings(max_examples=max_examples, **FUZZ_SETTINGS)
