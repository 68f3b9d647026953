"""Typed errors. Every error a user can cause derives from :class:`GautoaoError`.

The CLI turns a ``GautoaoError`` into a short message and exit code 2 (no traceback unless
``--debug``); anything else is a bug and keeps its traceback.
"""

from __future__ import annotations


class GautoaoError(Exception):
    """Base class of user-facing errors: bad input, missing dependency, hardware fault."""

    exit_code = 2


class ConfigError(GautoaoError):
    """A config file or override is invalid. The message names the YAML path of the bad value."""


class PluginError(GautoaoError):
    """A plugin is unknown, duplicated, failed to load, or is unusable on this machine."""


class MissingDependencyError(PluginError):
    """An optional package is not installed. The message names the extra to install."""

    def __init__(self, package: str, extra: str, what: str = "") -> None:
        hint = f"pip install 'gautoao[{extra}]'"
        prefix = f"{what} needs " if what else "needs "
        super().__init__(f"{prefix}the optional package '{package}', which is not installed; run: {hint}")
        self.package = package
        self.extra = extra


class CaptureError(GautoaoError):
    """A capture folder is unreadable or inconsistent. The message names the frame and problem."""


class FolderError(GautoaoError):
    """An output folder cannot be used: it is a file, an unrelated non-empty folder, or in use."""


class ShapeError(GautoaoError, ValueError):
    """An array does not have the documented layout. The message names the expected one."""


class HardwareError(GautoaoError):
    """A device fault: lost connection, protective stop, frame timeout, ..."""


class NotConnectedError(HardwareError):
    """A device method was called before ``connect()``."""


class FrameTimeoutError(HardwareError):
    """The camera delivered no frame within the timeout."""


class JointLimitError(HardwareError):
    """A motion target is outside the joint limits or the workspace; nothing was moved."""


class ArmFaultError(HardwareError):
    """The arm stopped (protective stop, emergency stop, lost connection) during a motion."""


class PoseEstimationError(GautoaoError):
    """Camera poses could not be estimated from the images (too few frames registered, no scale)."""


class SelectionError(GautoaoError):
    """A part selector gave no usable answer (after retries and fallbacks)."""
