"""The sim world as ``gautoao eval`` sees it: the object library, how to capture one object, and
the corruption knob of the simulated models (their common ``strength`` option)."""

from __future__ import annotations

import copy
from typing import Any

from gautoao_core.contributions import WorldSpec
from gautoao_core.errors import GautoaoError
from gautoao_core.truth import GroundTruthInfo

#: preprocess config key -> the simulated model that stands in for it.
SIM_MODELS = {"segmenter": "sim-sam", "clip": "sim-clip", "dino": "sim-dino"}


def objects() -> tuple[str, ...]:
    from .objects import OBJECT_NAMES

    return OBJECT_NAMES


def capture_overrides(name: str) -> list[str]:
    """Config overrides that make the sim camera record object ``name``."""
    return [f"capture.camera.object={name}"]


def with_strength(data: dict[str, Any], strength: float) -> dict[str, Any]:
    """A copy of the config data whose sim models corrupt their output ``strength`` times the defaults."""
    d = copy.deepcopy(data)
    for key, plugin in SIM_MODELS.items():
        ref = d.setdefault("preprocess", {}).setdefault(key, {"plugin": plugin})
        if not str(ref.get("plugin", "")).startswith("sim-"):
            raise GautoaoError(f"eval: corruption strengths apply to the simulated models; preprocess.{key} is "
                               f"'{ref.get('plugin')}' (evaluate real captures with `gautoao eval CAPTURE...`)")
        ref["strength"] = strength
    return d


def object_info(name: str) -> GroundTruthInfo:
    """The ground truth (description, parts, tasks) of object ``name``, without capturing it."""
    from .objects import build_object

    return GroundTruthInfo.from_json(build_object(name).labels_info())


def world() -> WorldSpec:
    return WorldSpec("sim", objects, capture_overrides, with_strength,
                     summary="the simulated object library; sim-sam, sim-clip and sim-dino corrupted by `strength`",
                     object_info=object_info)
