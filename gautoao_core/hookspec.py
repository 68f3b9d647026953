"""The one hook specification module of GauTOAO.

A plugin is any module or object with a function decorated by :data:`hookimpl` named after a hook
below. Third-party packages expose such a module through the entry-point group
``gautoao.plugins`` in their packaging metadata; the built-in plugins use the same group.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pluggy

PROJECT = "gautoao"
#: The single entry-point group every plugin distribution (built-in or not) registers under.
ENTRY_POINT_GROUP = "gautoao.plugins"

hookspec = pluggy.HookspecMarker(PROJECT)
#: Decorator for plugin implementations: ``@hookimpl def gautoao_components(): ...``
hookimpl = pluggy.HookimplMarker(PROJECT)

if TYPE_CHECKING:
    from .contributions import CommandSpec, WorldSpec
    from .registry import ComponentSpec


@hookspec
def gautoao_components() -> list[ComponentSpec]:
    """Return the components this plugin contributes.

    Returns a list of :class:`gautoao_core.registry.ComponentSpec`, each naming a kind
    (camera, arm, segmenter, feature_extractor, splatter, part_selector, pose_estimator), a name unique
    within the kind, a pydantic options model and a factory ``factory(options) -> instance``.

    Called once per plugin when the registry is built; all answers are collected (not first-wins).
    The implementation must be cheap: import heavy packages inside the factory, not here.
    """
    raise NotImplementedError


@hookspec
def gautoao_commands() -> list[CommandSpec]:
    """Return the CLI sub-commands this plugin contributes.

    Returns a list of :class:`gautoao_core.contributions.CommandSpec`: ``group`` "" adds
    ``gautoao NAME``, "bench" adds ``gautoao bench NAME`` (build it with
    :func:`gautoao_core.contributions.benchmark`), "export-onnx" adds ``gautoao export-onnx NAME``.
    A (group, name) pair taken by the core or another plugin is a PluginError.

    Called once per plugin when the registry is built; all answers are collected (not first-wins).
    The implementation must be cheap: the command's ``run`` imports what it needs.
    """
    raise NotImplementedError


@hookspec
def gautoao_worlds() -> list[WorldSpec]:
    """Return the simulated evaluation worlds this plugin contributes.

    Returns a list of :class:`gautoao_core.contributions.WorldSpec`: its object library, the
    config overrides that capture one object and the corruption knob of its simulated models.
    ``gautoao eval`` with no capture folder evaluates a world's objects. Names are unique.

    Called once per plugin when the registry is built; all answers are collected (not first-wins).
    """
    raise NotImplementedError
