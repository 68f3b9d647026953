"""Options of a batch run and the manifest that lists its captures (validated with pydantic)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from ..config import _format
from ..errors import ConfigError
from ..query.config import TaskSpec


class LocalCluster(BaseModel):
    """The Ray cluster started on this machine when no address is given."""

    model_config = ConfigDict(extra="forbid")

    num_cpus: int | None = Field(default=None, ge=1, description="CPUs the local cluster offers; null = every core.")
    num_gpus: int | None = Field(default=None, ge=0, description="GPUs the local cluster offers; null = those Ray detects.")
    object_store_mb: int = Field(default=200, ge=80, description=(
        "Ray object store size (MB); tasks pass only small records, so a small store is enough."))


class BatchConfig(BaseModel):
    """Per-task resource requests and retries (manifest section ``batch:``; CLI flags override)."""

    model_config = ConfigDict(extra="forbid")

    num_cpus: float = Field(default=1.0, gt=0, description="CPUs each capture's task requests from Ray.")
    num_gpus: float = Field(default=0.0, ge=0, description="GPUs each capture's task requests (fractions share a GPU).")
    memory_mb: int | None = Field(default=None, ge=1, description="Memory each task requests (MB); null = no request.")
    max_retries: int = Field(default=2, ge=0, description=(
        "Ray re-runs a task this many times when its worker dies (killed, out of memory, node lost)."))
    retries: int = Field(default=1, ge=0, description=(
        "Re-runs inside the task after a transient error (OSError: I/O, network, timeouts); bad input "
        "(a GautoaoError) is never retried."))
    retry_backoff_s: float = Field(default=1.0, ge=0, description="Wait before the first transient retry; doubles each time.")
    holdout_every: int = Field(default=6, ge=0, description=(
        "A capture with ground-truth labels withholds every k-th frame from the fit and is evaluated on "
        "them (docs/evaluation.md); 0 = no evaluation."))
    local: LocalCluster = Field(default_factory=LocalCluster, description="The local cluster (no --ray address).")


class CaptureEntry(BaseModel):
    """One capture of the manifest."""

    model_config = ConfigDict(extra="forbid")

    path: Path = Field(description="Capture folder (relative to the manifest).")
    name: str | None = Field(default=None, description="Run folder name under --out; null = the capture folder's name.")
    overrides: list[str] = Field(default_factory=list, description="key=value overrides for this capture only.")
    tasks: list[TaskSpec] | None = Field(default=None, description="Tasks for this capture; null = the config's (or its labels').")

    @field_validator("tasks", mode="before")
    @classmethod
    def _plain_tasks(cls, v: Any) -> Any:  # allow `tasks: [pour coffee into it, ...]`
        return [{"task": t} if isinstance(t, str) else t for t in v] if isinstance(v, list) else v

    @field_validator("name")
    @classmethod
    def _plain_name(cls, v: str | None) -> str | None:
        if v is not None and (not v or "/" in v or v.startswith(".")):
            raise ValueError("a name is one folder name (no '/', not starting with '.')")
        return v

    @property
    def run_name(self) -> str:
        return self.name or self.path.name


class Manifest(BaseModel):
    """A YAML manifest: base config, overrides for all, batch options, captures."""

    model_config = ConfigDict(extra="forbid")

    config: Path | None = Field(default=None, description="Base config (relative to the manifest); null = the demo preset.")
    overrides: list[str] = Field(default_factory=list, description="key=value overrides for every capture.")
    batch: BatchConfig = Field(default_factory=BatchConfig, description="Resources and retries.")
    captures: list[CaptureEntry] = Field(default_factory=list, description="The captures, one task each.")


def load_manifest(path: Path) -> Manifest:
    """A manifest file: YAML (a mapping as :class:`Manifest`, or a list of entries) or one capture per line.

    Relative paths resolve against the manifest's folder. Raises ConfigError naming the bad entry."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"cannot read manifest {path}: {exc.strerror or exc}") from None
    try:
        data: Any = yaml.safe_load(text)
    except yaml.YAMLError:
        data = None
    if isinstance(data, list):
        data = {"captures": data}
    elif not isinstance(data, dict):  # plain text: one capture per line, '#' starts a comment
        lines = [ln.split("#", 1)[0].strip() for ln in text.splitlines()]
        data = {"captures": [ln for ln in lines if ln]}
    data["captures"] = [{"path": c} if isinstance(c, str) else c for c in data.get("captures") or []]
    try:
        m = Manifest.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(f"invalid manifest {path}:\n  " + "\n  ".join(_format(exc))) from None
    base = path.resolve().parent
    if m.config is not None and not m.config.is_absolute():
        m.config = base / m.config
    for c in m.captures:
        if not c.path.is_absolute():
            c.path = base / c.path
    return m


def base_data(config: Path | None) -> dict[str, Any]:
    """Raw data of the base config: ``config``, else the shipped demo preset."""
    from importlib import resources

    try:
        text = config.read_text() if config else resources.files("gautoao_core").joinpath("presets/demo.yaml").read_text()
    except OSError as exc:
        raise ConfigError(f"cannot read config {config}: {exc.strerror or exc}") from None
    data = yaml.safe_load(text) or {}
    if not isinstance(data, dict):
        raise ConfigError(f"{config}: the top level must be a mapping of sections")
    return data
