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


def ref(kind: str) -> type[ComponentRef]:
    """The ComponentRef subclass for ``kind`` (one class per kind, created once)."""
    if kind not in _REFS:
        _REFS[kind] = type(f"{kind.title().replace('_', '')}Ref", (ComponentRef,), {"kind": kind, "__module__": __name__})
    return _REFS[kind]


_REFS: dict[str, type[ComponentRef]] = {}
CameraRef = ref("camera")
ArmRef = ref("arm")
SegmenterRef = ref("segmenter")
FeatureExtractorRef = ref("feature_extractor")
SplatterRef = ref("splatter")
PartSelectorRef = ref("part_selector")
PoseEstimatorRef = ref("pose_estimator")
