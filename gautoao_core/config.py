"""Run configs: YAML -> pydantic, with plugin options validated by each plugin's own model.

``load_config(path, overrides)`` parses and validates the structure; ``resolve(cfg, registry)``
validates every ``{plugin: NAME, ...}`` against the registry. Both raise ConfigError whose lines
name the YAML path of each bad value, e.g. ``reconstruct.splatter.tile_size: Input should be a
valid integer (got 'big')``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from .acquisition import CaptureLoopOptions, TrajectoryOptions
from .components import ArmRef, CameraRef, ComponentRef
from .errors import ConfigError, PluginError
from .preprocess.config import PreprocessConfig
from .query.config import QueryConfig
from .reconstruct.config import ReconstructConfig

Stage = Literal["capture", "preprocess", "reconstruct", "query"]
STAGES: tuple[Stage, ...] = ("capture", "preprocess", "reconstruct", "query")


class CaptureConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    camera: CameraRef = Field(default_factory=lambda: CameraRef(plugin="sim"), description="The static RGB-D camera.")
    arm: ArmRef = Field(default_factory=lambda: ArmRef(plugin="sim"), description="The arm holding the object.")
    T_W_C: list[list[float]] | None = Field(None, description=(
        "Camera pose in the robot base frame (4x4, metres). null = T_W_C_file, else the camera's own (simulation)."))
    T_W_C_file: Path | None = Field(None, description="calibration.json written by `gautoao calibrate` (relative to the config file).")
    input: Path | None = Field(None, description="Use this existing capture folder instead of capturing (relative to the config file).")
    trajectory: TrajectoryOptions = Field(default_factory=TrajectoryOptions, description="Poses to visit.")
    loop: CaptureLoopOptions = Field(default_factory=CaptureLoopOptions, description="How each pose is visited.")

    @field_validator("T_W_C")
    @classmethod
    def _four_by_four(cls, v: list[list[float]] | None) -> list[list[float]] | None:
        if v is not None and (len(v) != 4 or any(len(row) != 4 for row in v)):
            raise ValueError("expected a 4x4 matrix (4 rows of 4 numbers)")
        if v is not None and not all(math.isfinite(x) for row in v for x in row):
            raise ValueError("every entry must be a finite number")
        return v


class RunConfig(BaseModel):
    """A whole run: which stages, and the options of each."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field("run", description="Run name, used for the run folder when --out is not given.")
    seed: int = Field(0, ge=0, lt=2**63, description="Seed for every random choice of the run (simulation, initialisation).")
    stages: list[Stage] = Field(default_factory=lambda: list(STAGES), description="Stages to run, in pipeline order.")
    capture: CaptureConfig = Field(default_factory=CaptureConfig, description="Capture stage.")
    preprocess: PreprocessConfig = Field(default_factory=PreprocessConfig, description="Preprocess stage.")
    reconstruct: ReconstructConfig = Field(default_factory=ReconstructConfig, description="Reconstruct stage.")
    query: QueryConfig = Field(default_factory=QueryConfig, description="Query stage.")
    #: Folder the config file was read from (relative paths in it resolve against this).
    base_dir: Path = Field(Path("."), exclude=True, description="(set by the loader)")

    @field_validator("name")
    @classmethod
    def _plain_name(cls, v: str) -> str:
        # runs/<name>-NNN must stay inside runs/
        if not v or v.startswith(".") or any(c in v for c in "/\\\0"):
            raise ValueError("must be a plain folder name (no '/', '\\', leading '.')")
        return v


def _loc(loc: Sequence[Any]) -> str:
    return ".".join(str(p) for p in loc) or "(top level)"


def _format(err: ValidationError, prefix: str = "") -> list[str]:
    lines = []
    for e in err.errors():
        path = ".".join(x for x in (prefix, _loc(e["loc"])) if x)
        msg = "unknown key (not an option here; check the spelling)" if e["type"] == "extra_forbidden" else e["msg"]
        got = "" if e["type"] in ("missing", "extra_forbidden") else f" (got {e.get('input')!r})"
        lines.append(f"{path}: {msg}{got}")
    return lines


def _invalid(head: str, problems: list[str]) -> ConfigError:
    """One line for one problem, else one line per problem under the head."""
    if len(problems) == 1:
        return ConfigError(f"{head}: {problems[0]}")
    return ConfigError(f"{head}:\n  " + "\n  ".join(problems))


def apply_overrides(data: dict[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """Apply ``dotted.key=value`` overrides (value parsed as YAML) to a raw config mapping."""
    for item in overrides:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"override {item!r}: expected dotted.key=value, e.g. reconstruct.iterations=200")
        try:
            value = yaml.safe_load(text) if text.strip() else ""
        except yaml.YAMLError as exc:
            raise ConfigError(f"override {item!r}: value is not valid YAML ({exc})") from None
        node = data
        parts = key.strip().split(".")
        for p in parts[:-1]:
            nxt = node.get(p)
            if nxt is None:
                nxt = node[p] = {}
            if not isinstance(nxt, dict):
                raise ConfigError(f"override {item!r}: '{p}' is not a section")
            node = nxt
        node[parts[-1]] = value
    return data


#: The demo preset shipped inside the package (``configs/demo.yaml`` is the same file).
DEMO_PRESET = "demo.yaml"


def preset_path(name: str = DEMO_PRESET) -> Path:
    """A preset shipped inside the package (``gautoao_core/presets/NAME``)."""
    from importlib import resources

    return Path(str(resources.files("gautoao_core") / "presets" / name))


def load_config(path: str | Path | None = None, overrides: Sequence[str] = (), *,
                data: dict[str, Any] | None = None) -> RunConfig:
    """Load a YAML config (or ``data``) with overrides. Raises ConfigError with YAML paths."""
    base = Path(".")
    if data is None and path is not None:
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError(f"cannot read config {p}: {exc.strerror or exc}") from None
        except UnicodeDecodeError:
            raise ConfigError(f"{p}: not a text file (not UTF-8); give a YAML config") from None
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ConfigError(f"{p}: not valid YAML: {exc}") from None
        base = p.resolve().parent
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise ConfigError(f"{path or 'config'}: the top level must be a mapping of sections, got {type(data).__name__}")
    data = apply_overrides(data, overrides)
    bad = _non_finite(data)
    if bad:
        # YAML writes them .nan / .inf; no option means them, and they would reach the numbers as NaNs
        raise _invalid(f"invalid config {path}" if path else "invalid config",
                       [f"{where}: {value} is not a finite number; give a finite value" for where, value in bad])
    try:
        cfg = RunConfig.model_validate(data)
    except ValidationError as exc:
        raise _invalid(f"invalid config {path}" if path else "invalid config", _format(exc)) from None
    cfg.base_dir = base
    return cfg


def _non_finite(data: Any, path: str = "") -> list[tuple[str, float]]:
    """(dotted path, value) of every NaN or infinite number in config data."""
    if isinstance(data, float):
        return [] if math.isfinite(data) else [(path or "config", data)]
    items = data.items() if isinstance(data, dict) else enumerate(data) if isinstance(data, list) else ()
    return [bad for k, v in items for bad in _non_finite(v, f"{path}.{k}" if path else str(k))]


def iter_components(model: BaseModel, prefix: str = "") -> list[tuple[str, ComponentRef]]:
    """Every ComponentRef in the config with its dotted path, in field order."""
    found: list[tuple[str, ComponentRef]] = []

    def walk(value: Any, path: str) -> None:
        if isinstance(value, ComponentRef):
            found.append((path, value))
        elif isinstance(value, BaseModel):
            for name in type(value).model_fields:
                walk(getattr(value, name), f"{path}.{name}" if path else name)
        elif isinstance(value, (list, tuple)):
            for i, v in enumerate(value):
                walk(v, f"{path}.{i}")

    walk(model, prefix)
    return found


def resolve(cfg: RunConfig, registry: Any, *, stages: Sequence[str] | None = None) -> RunConfig:
    """Validate every component's options with its plugin's model (for the given stages only).

    Collects all problems, then raises one ConfigError listing each with its YAML path.
    """
    wanted = set(stages if stages is not None else cfg.stages)
    problems: list[str] = []
    for path, comp in iter_components(cfg):
        if path.split(".")[0] not in wanted:
            continue
        try:
            spec = registry.get(comp.kind, comp.plugin)
        except PluginError as exc:
            problems.append(f"{path}.plugin: {exc}")
            continue
        try:
            comp._options = spec.options.model_validate(comp.raw_options())
        except ValidationError as exc:
            problems.extend(_format(exc, path))
    if "capture" in wanted:
        problems.extend(_capture_inputs(cfg))
    if problems:
        raise _invalid("invalid config", problems)
    return cfg


def _capture_inputs(cfg: RunConfig) -> list[str]:
    """Problems with the files the capture stage reads first (so ``config validate`` finds them)."""
    cc = cfg.capture
    if cc.input is not None or cc.T_W_C is not None or cc.T_W_C_file is None:
        return []
    from .calibration import load_T_W_C

    try:
        load_T_W_C(resolve_path(cfg, cc.T_W_C_file))  # type: ignore[arg-type]
    except ConfigError as exc:
        return [str(exc)]
    return []


def resolve_path(cfg: RunConfig, p: Path | None) -> Path | None:
    """A path from the config, relative to the config file's folder."""
    if p is None:
        return None
    return p if p.is_absolute() else (cfg.base_dir / p)


# ----------------------------------------------------------------------------- show / reference
def _field_comment(model: type[BaseModel], name: str) -> str:
    f = model.model_fields[name]
    return (f.description or "").strip()


def show(cfg: RunConfig) -> str:
    """The resolved config as YAML, each key preceded by its description."""
    out: list[str] = []

    def emit(value: Any, indent: int, model: type[BaseModel] | None, key: str | None) -> None:
        pad = "  " * indent
        if key is not None and model is not None and key in model.model_fields:
            desc = _field_comment(model, key)
            if desc:
                out.append(f"{pad}# {desc}")
        if isinstance(value, ComponentRef):
            out.append(f"{pad}{key}:")
            out.append(f"{pad}  plugin: {value.plugin}")
            opts = value._options
            if opts is not None:
                for name in type(opts).model_fields:
                    emit_scalar(getattr(opts, name), indent + 1, type(opts), name)
            else:
                for k, v in value.raw_options().items():
                    out.append(f"{pad}  {k}: {yaml.safe_dump(v, default_flow_style=True).strip()}")
            return
        if isinstance(value, BaseModel):
            if key is not None:
                out.append(f"{pad}{key}:")
                indent += 1
            for name in type(value).model_fields:
                if type(value).model_fields[name].exclude:
                    continue
                emit(getattr(value, name), indent, type(value), name)
            return
        if isinstance(value, list) and value and isinstance(value[0], BaseModel):
            out.append(f"{pad}{key}:")
            for item in value:
                sub: list[str] = []
                saved = len(out)
                emit(item, indent + 2, None, None)
                sub = out[saved:]
                del out[saved:]
                first = True
                for line in sub:
                    if first and not line.lstrip().startswith("#"):
                        out.append(f"{pad}  - {line.strip()}")
                        first = False
                    else:
                        out.append(line)
            return
        emit_scalar(value, indent, None, key)

    def emit_scalar(value: Any, indent: int, model: type[BaseModel] | None, key: str | None) -> None:
        pad = "  " * indent
        if model is not None and key is not None:
            desc = _field_comment(model, key)
            if desc:
                out.append(f"{pad}# {desc}")
        if isinstance(value, BaseModel):
            out.append(f"{pad}{key}:")
            for name in type(value).model_fields:
                emit_scalar(getattr(value, name), indent + 1, type(value), name)
            return
        if isinstance(value, Path):
            value = str(value)
        dumped = yaml.safe_dump(_jsonable(value), default_flow_style=True, width=1000).strip()
        if dumped.endswith("\n..."):
            dumped = dumped[:-4].strip()
        out.append(f"{pad}{key}: {dumped.removesuffix('...').strip()}")

    emit(cfg, 0, None, None)
    return "\n".join(out) + "\n"


def _jsonable(v: Any) -> Any:
    if isinstance(v, BaseModel):
        return v.model_dump(mode="json")
    if isinstance(v, Path):
        return str(v)
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return v


def to_dict(cfg: RunConfig) -> dict[str, Any]:
    """The resolved config as plain data (components with all their options), for run folders."""

    def conv(value: Any) -> Any:
        if isinstance(value, ComponentRef):
            return value.describe()
        if isinstance(value, BaseModel):
            return {k: conv(getattr(value, k)) for k, f in type(value).model_fields.items() if not f.exclude}
        if isinstance(value, (list, tuple)):
            return [conv(v) for v in value]
        if isinstance(value, Path):
            return str(value)
        return value

    return conv(cfg)


def model_reference(model: type[BaseModel], title: str) -> str:
    """Markdown table of a model's options (name, type, default, description)."""
    rows = [f"### {title}", "", "| option | type | default | description |", "|---|---|---|---|"]
    for name, f in model.model_fields.items():
        if f.exclude:
            continue
        ann = getattr(f.annotation, "__name__", None) or str(f.annotation).replace("typing.", "")
        if f.default_factory is not None:
            try:
                default = f.default_factory()  # type: ignore[call-arg]
            except TypeError:
                default = "(computed)"
        else:
            default = f.default
        if isinstance(default, ComponentRef):
            default = f"plugin: {default.plugin}"
        elif isinstance(default, BaseModel):
            default = "(section)"
        elif isinstance(default, list) and default and isinstance(default[0], BaseModel):
            default = [d.plugin if isinstance(d, ComponentRef) else d.model_dump() for d in default]
        text = "" if str(default) == "PydanticUndefined" else f"`{default}`"
        rows.append(f"| `{name}` | `{ann}` | {text} | {(f.description or '').replace('|', '/')} |")
    return "\n".join(rows) + "\n"


def reference_markdown(registry: Any) -> str:
    """The config reference (docs/config-reference.md): every section and every plugin's options."""
    parts = ["# Config reference", "",
             "Generated from the option models by `gautoao config reference`; do not edit by hand.", "",
             "## Run sections", ""]
    parts.append(model_reference(RunConfig, "top level"))

    def sections(title: str, model: type[BaseModel]) -> None:
        # every nested option section too (reconstruct.fit, query.two_stage, ...), depth first
        parts.append(model_reference(model, title))
        for name, f in model.model_fields.items():
            sub = f.annotation
            if isinstance(sub, type) and issubclass(sub, BaseModel) and not issubclass(sub, ComponentRef):
                sections(f"{title}.{name}", sub)

    for title, model in (("capture", CaptureConfig), ("preprocess", PreprocessConfig),
                         ("reconstruct", ReconstructConfig), ("query", QueryConfig)):
        sections(title, model)
    parts += ["## Plugins", "", "Each component is written `{plugin: NAME, ...options}`.", ""]
    for spec in registry.specs():
        parts.append(model_reference(spec.options, f"{spec.kind} `{spec.name}` ({spec.distribution})").rstrip()
                     + f"\n\n{spec.summary}\n")
    return "\n".join(parts)
