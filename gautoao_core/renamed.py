"""Options that moved: an old key fails with exit 2 naming the key to set instead.

An options model whose keys moved lists them in a table (old key -> new path, both relative to the
model's own place in the config) and refuses them in a ``mode="before"`` validator with
:func:`refuse_moved`; a key that became a section names the section's option that takes the old
scalar value (``reconstruct.fit.shading: none`` -> ``reconstruct.fit.shading.model: none``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .errors import ConfigError


def refuse_moved(data: Any, where: str, moved: Mapping[str, str], sections: Mapping[str, str] | None = None) -> Any:
    """``data`` unchanged, or a ConfigError naming each moved key of it and its new place.

    where: the model's dotted place in the config (``reconstruct.fit``); moved: old key -> new path
    under ``where``; sections: key that became a section -> the section's option that takes a scalar.
    """
    if not isinstance(data, dict):
        return data
    hints = [f"{where}.{k} -> {where}.{v}" for k, v in moved.items() if k in data]
    hints += [f"{where}.{k}: {data[k]} -> {where}.{k}.{leaf}: {data[k]}" for k, leaf in (sections or {}).items()
              if k in data and isinstance(data[k], (str, int, float))]
    if hints:
        raise ConfigError(f"{where}: options moved; set " + "; ".join(hints))
    return data
