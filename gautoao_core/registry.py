"""Plugin discovery and the component registry (pluggy underneath).

``load_registry()`` builds a :class:`Registry` from every distribution that declares the
``gautoao.plugins`` entry-point group (the built-ins included); set ``GAUTOAO_DISABLE_PLUGIN_AUTOLOAD=1``
to skip discovery, and register plugins yourself with :meth:`Registry.register_plugin` (tests do).
Nothing is discovered at import time.
"""

from __future__ import annotations

import importlib.metadata as md
import os
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import pluggy
from pydantic import BaseModel, ConfigDict

from . import hookspec
from .contributions import COMMAND_GROUPS, CommandSpec, WorldSpec
from .errors import PluginError
from .types import KINDS, Kind

#: Set to 1/true to stop entry-point discovery (only plugins registered by hand are used).
DISABLE_AUTOLOAD_ENV = "GAUTOAO_DISABLE_PLUGIN_AUTOLOAD"


class PluginOptions(BaseModel):
    """Base of every plugin's options model: unknown keys are rejected, every field documented."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True)


@dataclass(frozen=True)
class ComponentSpec:
    """One component a plugin contributes.

    kind: one of KINDS. name: unique within the kind, written ``plugin: NAME`` in YAML.
    options: pydantic model of its options (subclass :class:`PluginOptions`).
    factory: ``factory(options_instance) -> component`` (imports heavy packages lazily).
    summary: one line for ``gautoao plugins``.
    check: optional ``check() -> None | str``; a string is the reason it is unusable here
    (missing package, no GPU, ...). It must not raise and must be cheap-ish.
    """

    kind: Kind
    name: str
    options: type[BaseModel]
    factory: Callable[[Any], Any]
    summary: str = ""
    check: Callable[[], str | None] | None = None
    #: Filled by the registry: the distribution (or "<name>" for plugins registered by hand).
    distribution: str = ""

    def availability(self, options: Any = None) -> tuple[bool, str]:
        """(usable, reason). ``options`` (validated) go to a check that takes one argument, so a
        check can test the files those options name; without them it judges the defaults."""
        if self.check is None:
            return True, ""
        try:
            check: Any = self.check  # declared without arguments; option-aware checks take one
            reason = check(options) if options is not None and _takes_argument(check) else check()
        except Exception as exc:  # a broken check must not hide the other plugins
            return False, f"availability check failed: {type(exc).__name__}: {exc}"
        return (reason is None), (reason or "")


def _split_target(target: str) -> tuple[str, str]:
    module, sep, attr = target.partition(":")
    if not (module and sep and attr):
        raise PluginError(f"target {target!r}: write it as 'package.module:attribute'")
    return module, attr


def import_target(target: str) -> Any:
    """The object ``"package.module:attribute"`` names (the module is imported now)."""
    import importlib

    module, attr = _split_target(target)
    return getattr(importlib.import_module(module), attr)


def lazy(target: str) -> Callable[[Any], Any]:
    """The factory of a component whose implementation is ``"package.module:attribute"``: the module
    is imported when the component is first built (never when the plugin registers), then
    ``attribute(options)`` makes the component. The one way the built-in plugins write factories."""
    _split_target(target)

    def factory(options: Any) -> Any:
        return import_target(target)(options)

    factory.__qualname__ = factory.__name__ = f"lazy({target})"
    return factory


def lazy_check(target: str) -> Callable[..., str | None]:
    """A component's availability check ``"package.module:function"``, imported when first run;
    ``function(options)`` gets the validated options when the registry has them, else no argument."""
    _split_target(target)

    def check(options: Any = None) -> str | None:
        fn = import_target(target)
        return fn(options) if options is not None else fn()

    check.__qualname__ = check.__name__ = f"lazy_check({target})"
    return check


@dataclass
class LoadFailure:
    """A plugin entry point that could not be imported or answered badly."""

    distribution: str
    entry_point: str
    error: str


@dataclass
class Registry:
    """All components by (kind, name), plus the plugins that failed to load."""

    manager: pluggy.PluginManager = field(default_factory=lambda: _new_manager())
    failures: list[LoadFailure] = field(default_factory=list)
    _components: dict[tuple[str, str], ComponentSpec] = field(default_factory=dict)
    _commands: dict[tuple[str, str], CommandSpec] = field(default_factory=dict)
    _worlds: dict[str, WorldSpec] = field(default_factory=dict)

    def register_plugin(self, plugin: object, distribution: str = "<direct>") -> None:
        """Register a plugin object or module and add its components, commands and worlds.

        Raises PluginError when a name is already taken (naming both providers) or a spec is
        malformed; in that case nothing of this plugin is added.
        """
        name = getattr(plugin, "__name__", None) or type(plugin).__name__
        if self.manager.is_registered(plugin):
            return
        self.manager.register(plugin, name=f"{distribution}:{name}")
        try:
            staged: dict[tuple[str, str], ComponentSpec] = {}
            for spec in _answers(plugin, "gautoao_components"):
                self._validate_spec(spec, distribution)
                key = (spec.kind, spec.name)
                prior = self._components.get(key) or staged.get(key)
                if prior is not None:
                    raise PluginError(
                        f"duplicate {spec.kind} plugin name '{spec.name}': provided by "
                        f"'{prior.distribution}' and by '{distribution}'; uninstall one of them")
                staged[key] = replace(spec, distribution=distribution)
            commands = _stage(self._commands, _answers(plugin, "gautoao_commands"), CommandSpec, distribution,
                              lambda c: (c.group, c.name), lambda c: f"command 'gautoao {c.group} {c.name}'".replace("  ", " "))
            worlds = _stage(self._worlds, _answers(plugin, "gautoao_worlds"), WorldSpec, distribution,
                            lambda w: w.name, lambda w: f"evaluation world '{w.name}'")
            for c in commands.values():
                if c.group not in COMMAND_GROUPS:
                    raise PluginError(f"command '{c.name}' from '{distribution}' extends unknown group '{c.group}'; "
                                      f"groups: {', '.join(repr(g) for g in COMMAND_GROUPS)}")
        except Exception:
            self.manager.unregister(plugin)
            raise
        self._components.update(staged)
        self._commands.update(commands)
        self._worlds.update(worlds)

    def load_entry_points(self) -> None:
        """Import every ``gautoao.plugins`` entry point; failures are recorded, not raised."""
        for ep in _entry_points():
            dist = ep.dist.name if ep.dist is not None else "<unknown>"
            try:
                module = ep.load()
                self.register_plugin(module, distribution=dist)
            except Exception as exc:  # report which distribution broke, keep the others
                self.failures.append(LoadFailure(dist, f"{ep.name} = {ep.value}", f"{type(exc).__name__}: {exc}"))

    def specs(self, kind: str | None = None) -> list[ComponentSpec]:
        items = [s for s in self._components.values() if kind is None or s.kind == kind]
        return sorted(items, key=lambda s: (KINDS.index(s.kind), s.name))

    def names(self, kind: str) -> list[str]:
        return [s.name for s in self.specs(kind)]

    def get(self, kind: str, name: str) -> ComponentSpec:
        """The spec of ``name``; PluginError listing the valid names if unknown."""
        if kind not in KINDS:
            raise PluginError(f"unknown component kind '{kind}'; kinds are: {', '.join(KINDS)}")
        spec = self._components.get((kind, name))
        if spec is None:
            known = ", ".join(self.names(kind)) or "(none installed)"
            raise PluginError(f"unknown {kind} plugin '{name}'; installed {kind} plugins: {known}")
        return spec

    def commands(self, group: str) -> list[CommandSpec]:
        """The plugin commands of ``group`` ("" = top level, "bench", "export-onnx"), in registration order."""
        return [c for (g, _), c in self._commands.items() if g == group]

    def worlds(self) -> list[WorldSpec]:
        """The evaluation worlds, by name."""
        return [self._worlds[k] for k in sorted(self._worlds)]

    def world(self, name: str | None = None) -> WorldSpec:
        """The world ``name``, or the only one installed; PluginError listing the installed ones."""
        known = ", ".join(self._worlds) or "(none installed)"
        if name is None and len(self._worlds) == 1:
            return next(iter(self._worlds.values()))
        if name is None or name not in self._worlds:
            what = "name one of them" if name is None else f"unknown evaluation world '{name}'"
            raise PluginError(f"{what}; installed evaluation worlds: {known}")
        return self._worlds[name]

    def create(self, kind: str, name: str, options: Any = None) -> Any:
        """Validate ``options`` (a mapping or model instance) and build the component."""
        spec = self.get(kind, name)
        opts = options if isinstance(options, spec.options) else spec.options.model_validate(options or {})
        ok, reason = spec.availability(opts)
        if not ok:
            raise PluginError(f"{kind} plugin '{name}' is not usable here: {reason}")
        return spec.factory(opts)

    @staticmethod
    def _validate_spec(spec: object, distribution: str) -> None:
        if not isinstance(spec, ComponentSpec):
            raise PluginError(f"plugin from '{distribution}' returned {type(spec).__name__}, expected ComponentSpec")
        if spec.kind not in KINDS:
            raise PluginError(f"plugin from '{distribution}' declares unknown kind '{spec.kind}'; kinds: {', '.join(KINDS)}")
        if not spec.name or not spec.name.replace("-", "").replace("_", "").isalnum():
            raise PluginError(f"plugin from '{distribution}': invalid {spec.kind} name {spec.name!r} (use letters, digits, - and _)")
        if not (isinstance(spec.options, type) and issubclass(spec.options, BaseModel)):
            raise PluginError(f"{spec.kind} plugin '{spec.name}' from '{distribution}': options must be a pydantic model class")
        if not callable(spec.factory):
            raise PluginError(f"{spec.kind} plugin '{spec.name}' from '{distribution}': factory is not callable")


def _takes_argument(fn: Callable[..., Any]) -> bool:
    import inspect

    try:
        params = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):
        return False
    return any(p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD, p.VAR_POSITIONAL) for p in params)


def _answers(plugin: object, hook: str) -> list[Any]:
    impl = getattr(plugin, hook, None)
    return list(impl() if impl is not None else [])


def _stage(have: dict[Any, Any], specs: list[Any], cls: type[Any], distribution: str, key: Callable[[Any], Any],
           what: Callable[[Any], str]) -> dict[Any, Any]:
    """The specs of one hook answer, checked for type and name clashes, with their distribution set."""
    staged: dict[Any, Any] = {}
    for spec in specs:
        if not isinstance(spec, cls):
            raise PluginError(f"plugin from '{distribution}' returned {type(spec).__name__}, expected {cls.__name__}")
        if not spec.name or not spec.name.replace("-", "").replace("_", "").isalnum():
            raise PluginError(f"plugin from '{distribution}': invalid name {spec.name!r} (use letters, digits, - and _)")
        prior = have.get(key(spec)) or staged.get(key(spec))
        if prior is not None:
            raise PluginError(f"duplicate {what(spec)}: provided by '{prior.distribution}' and by '{distribution}'; "
                              "uninstall one of them")
        staged[key(spec)] = replace(spec, distribution=distribution)
    return staged


def _new_manager() -> pluggy.PluginManager:
    pm = pluggy.PluginManager(hookspec.PROJECT)
    pm.add_hookspecs(hookspec)
    return pm


def _entry_points() -> list[md.EntryPoint]:
    return sorted(md.entry_points(group=hookspec.ENTRY_POINT_GROUP), key=lambda e: (e.dist.name if e.dist else "", e.name))


def autoload_disabled() -> bool:
    return os.environ.get(DISABLE_AUTOLOAD_ENV, "").strip().lower() in {"1", "true", "yes", "on"}


def load_registry(autoload: bool | None = None) -> Registry:
    """A fresh registry; discovers entry points unless disabled by argument or environment."""
    reg = Registry()
    if autoload if autoload is not None else not autoload_disabled():
        reg.load_entry_points()
    return reg
