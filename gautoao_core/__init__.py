"""GauTOAO: task-oriented understanding of an object held in a robot's gripper.

The public facade; see docs/architecture.md and docs/python-api.md. Importing this package loads
no model, no device SDK and no torch; plugins are discovered only when :func:`load_registry` is
called, and the registry's names (numpy, pydantic) and :class:`Scene`, :class:`Answer` and
:func:`run` (gautoao_core.api) import on first use, so the CLI starts without them.
"""

from typing import TYPE_CHECKING, Any

from . import kernel_cache, omp_wait
from .errors import GautoaoError
from .hookspec import hookimpl

if TYPE_CHECKING:
    from .api import Answer, Scene, run
    from .registry import ComponentSpec, PluginOptions, Registry, load_registry

__version__ = "0.1.0"
__all__ = ["Answer", "ComponentSpec", "GautoaoError", "PluginOptions", "Registry", "Scene", "__version__", "hookimpl",
           "load_registry", "run"]

_LAZY = {"Answer": "api", "Scene": "api", "run": "api", "ComponentSpec": "registry", "PluginOptions": "registry",
         "Registry": "registry", "load_registry": "registry"}

omp_wait.configure()  # before torch or numba load an OpenMP runtime: idle workers sleep instead of spinning
kernel_cache.configure()  # before any kernel module imports numba: the cache outside the package


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'gautoao_core' has no attribute {name!r}")
