"""GauTOAO: task-oriented understanding of an object held in a robot's gripper.

The public facade; see docs/architecture.md. Importing this package loads no model, no device
SDK and no torch; plugins are discovered only when :func:`load_registry` is called.
"""

from .errors import GautoaoError
from .hookspec import hookimpl
from .registry import ComponentSpec, PluginOptions, Registry, load_registry

__version__ = "0.1.0"
__all__ = ["ComponentSpec", "GautoaoError", "PluginOptions", "Registry", "__version__", "hookimpl", "load_registry"]
