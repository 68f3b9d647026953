"""Component references in configs: ``{plugin: NAME, ...options}``.

A reference is parsed in two steps: the config file is validated structurally (the ``plugin`` key
must be present), then :func:`gautoao_core.config.resolve` validates the remaining keys against the
named plugin's own options model, so an unknown or mistyped option of any plugin, built-in or
third-party, is reported with its YAML path.
"""

from __future__ import annotations

from typing import Any, ClassVar

from pydantic import BaseModel, ConfigDict, Field, PrivateAttr


class ComponentRef(BaseModel):
    """``plugin`` names the component; every other key is an option of that plugin."""

    model_config = ConfigDict(extra="allow")
    kind: ClassVar[str] = ""

    plugin: str = Field(description="Name of the plugin (see `gautoao plugins`).")
    _options: BaseModel | None = PrivateAttr(default=None)

    def raw_options(self) -> dict[str, Any]:
        return dict(self.model_extra or {})

    @property
    def options(self) -> BaseModel:
        if self._options is None:
            raise RuntimeError("component options are not resolved; call gautoao_core.config.resolve() first")
        return self._options

    def create(self, registry: Any) -> Any:
        """Build the component from the registry (options validated by its model)."""
        return registry.create(self.kind, self.plugin, self._options if self._options is not None else self.raw_options())

    def describe(self) -> dict[str, Any]:
        """``{plugin, **options}`` with every default filled in (after resolve)."""
        opts = self._options.model_dump(mode="json") if self._options is not None else self.raw_options()
        return {"plugin": self.plugin, **opts}


# One class per kind, declared (not built by a factory) so type checkers see them as types.
class CameraRef(ComponentRef):
    kind: ClassVar[str] = "camera"


class ArmRef(ComponentRef):
    kind: ClassVar[str] = "arm"


class SegmenterRef(ComponentRef):
    kind: ClassVar[str] = "segmenter"


class FeatureExtractorRef(ComponentRef):
    kind: ClassVar[str] = "feature_extractor"


class SplatterRef(ComponentRef):
    kind: ClassVar[str] = "splatter"


class PartSelectorRef(ComponentRef):
    kind: ClassVar[str] = "part_selector"


class PoseEstimatorRef(ComponentRef):
    kind: ClassVar[str] = "pose_estimator"
