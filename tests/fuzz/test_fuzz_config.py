"""Fuzz: mutated configs and overrides. `config validate` exits 0 or 2; a config it accepts runs
(preprocess of a tiny capture) to exit 0 or 2, never a traceback; nothing outside the run folder
changes."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import pytest
import yaml
from fuzz_inputs import (
    SCALARS,
    apply_json_edit,
    check_property,
    cli_exit,
    fuzz_settings,
    json_edit,
    json_paths,
    like,
    make_outside,
    preprocess_config,
    write_config,
)
from hypothesis import given
from hypothesis import strategies as st


@pytest.fixture(scope="module")
def full_config(base_capture) -> dict[str, Any]:
    """The preprocess config with every default of every section and plugin written out."""
    from gautoao_core.config import load_config, resolve, to_dict
    from gautoao_core.registry import load_registry

    cfg = load_config(data={**preprocess_config(base_capture), "stages": ["capture", "preprocess", "reconstruct",
                                                                            "query"]})
    resolve(cfg, load_registry())
    return to_dict(cfg)


def _keys(doc: dict[str, Any]) -> list[str]:
    return sorted(".".join(str(k) for k in p) for p in json_paths(doc) if p and all(isinstance(k, str) for k in p))


@fuzz_settings(max_examples=100)
@given(data=st.data())
def test_validate_exits_0_or_2(full_config, data):
    doc = full_config
    for e in data.draw(st.lists(json_edit(full_config), min_size=1, max_size=4), label="edits"):
        doc = apply_json_edit(doc, e)
    overrides = data.draw(st.lists(st.tuples(st.sampled_from(_keys(full_config)) | st.text(max_size=6),
                                             st.text(max_size=8) | SCALARS.map(lambda v: yaml.safe_dump(v).strip())),
                                   max_size=2), label="overrides")
    raw = data.draw(st.sampled_from(["yaml", "truncated", "bytes"]), label="file")
    with tempfile.TemporaryDirectory(prefix="gautoao-fuzz-") as t:
        tmp = Path(t)
        outside = make_outside(tmp)
        cfg = tmp / "cfg.yaml"
        write_config(cfg, doc, outside)
        if raw == "truncated":
            cfg.write_bytes(cfg.read_bytes()[: len(cfg.read_bytes()) // 3])
        elif raw == "bytes":
            cfg.write_bytes(b"\x00\xff" + cfg.read_bytes()[:40])
        argv = ["config", "validate", str(cfg), *(a for k, v in overrides for a in ("-o", f"{k}={v}"))]
        check_property(argv, tmp, None)


@fuzz_settings(max_examples=40)
@given(data=st.data())
def test_a_config_that_validates_runs_to_0_or_2(base_capture, data):
    doc = preprocess_config(base_capture)
    full = _with_defaults(doc)
    leaves = [p for p in json_paths(full) if p and p[0] in ("seed", "name", "capture", "preprocess")]
    for _ in range(data.draw(st.integers(1, 2), label="number of edits")):
        path = data.draw(st.sampled_from(leaves), label="path")
        try:
            current = _get(full, path)
        except (KeyError, IndexError, TypeError):
            continue  # an earlier edit replaced a section above this path
        value = data.draw(like(current), label="value")
        full = apply_json_edit(full, ("replace", path, value))
    with tempfile.TemporaryDirectory(prefix="gautoao-fuzz-") as t:
        tmp = Path(t)
        outside = make_outside(tmp)
        cfg = tmp / "cfg.yaml"
        write_config(cfg, {**full, "stages": ["preprocess"]}, outside)
        rc, _ = cli_exit(["config", "validate", str(cfg)])
        if rc == 0:
            check_property(["run", str(cfg), "--out", str(tmp / "run")], tmp, tmp / "run")


def _get(doc: Any, path: tuple[Any, ...]) -> Any:
    for k in path:
        doc = doc[k]
    return doc


_DEFAULTS: dict[str, Any] = {}


def _with_defaults(doc: dict[str, Any]) -> dict[str, Any]:
    """``doc`` (capture + preprocess sections) with every default written out (computed once)."""
    if not _DEFAULTS:
        from gautoao_core.config import load_config, resolve, to_dict
        from gautoao_core.registry import load_registry

        d = to_dict(resolve(load_config(data=doc), load_registry()))
        _DEFAULTS.update({k: d[k] for k in ("name", "seed", "capture", "preprocess")})
    return {**_DEFAULTS, "capture": {**_DEFAULTS["capture"], "input": doc["capture"]["input"]}}
