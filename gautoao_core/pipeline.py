"""The pipeline runner and the run folder.

Run folder layout (docs/architecture.md)::

    RUN/
      config.yaml        the resolved config (every default filled in)
      capture/           the capture folder (capture stage, or a copy reference via capture.input)
      preprocess/        masks, depth-coverage report, per-frame features (preprocess stage)
      scene/             Gaussians (PLY), features sidecar, metadata (reconstruct stage)
      results/<task>/    result.json, part.ply, heat maps (query stage)
      report.html        the page a person looks at
      run.json           stages run, timings, versions, config digest (:class:`RunRecord`)

Every stage reads and writes only files in the run folder, so any stage can be re-run alone.
Before anything is written the folder is checked (a file, or a non-empty folder holding anything
but the entries above, is refused), locked for the whole run (``folders.folder_lock``: a second
run on it is refused with the first one's pid) and each stage's own refusals are checked (the
capture stage: an existing capture without ``--resume``, a resume with other devices).
"""

from __future__ import annotations

import importlib
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import yaml
from pydantic import ConfigDict, Field

from .capture import atomic_write_bytes
from .config import STAGES, RunConfig, resolve, resolve_path, to_dict
from .errors import FolderError, GautoaoError
from .folders import RUN_ENTRIES, check_output_dir, folder_lock, make_dir
from .logs import get_logger
from .records import StageRecord

log = get_logger(__name__)

#: stage name -> "module:function"; each function takes a RunContext.
STAGE_FUNCTIONS = {
    "capture": "gautoao_core.stages:capture_stage",
    "preprocess": "gautoao_core.preprocess.stage:run",
    "reconstruct": "gautoao_core.reconstruct.stage:run",
    "query": "gautoao_core.query.stage:run",
}


@dataclass
class RunContext:
    """What a stage gets: the resolved config, the registry, the run folder (stages log through
    their module's logger, :mod:`gautoao_core.logs`)."""

    cfg: RunConfig
    registry: Any
    run_dir: Path
    timings: dict[str, float] = field(default_factory=dict)
    resume: bool = False

    @property
    def capture_dir(self) -> Path:
        given = resolve_path(self.cfg, self.cfg.capture.input)
        return given if given is not None else self.run_dir / "capture"

    @property
    def preprocess_dir(self) -> Path:
        return self.run_dir / "preprocess"

    @property
    def scene_dir(self) -> Path:
        return self.run_dir / "scene"

    @property
    def results_dir(self) -> Path:
        return self.run_dir / "results"


def _stage_fn(name: str) -> Callable[[RunContext], Any]:
    mod, _, fn = STAGE_FUNCTIONS[name].partition(":")
    try:
        module = importlib.import_module(mod)
    except ModuleNotFoundError as exc:
        if exc.name == mod:
            raise GautoaoError(f"stage '{name}' is not available in this version") from None
        raise
    return getattr(module, fn)


def run_pipeline(cfg: RunConfig, registry: Any, run_dir: str | Path, *, resume: bool = False) -> RunContext:
    """Resolve the config, check and lock the run folder, write the config into it, and run its
    stages in order (the lock is held until the last stage ends). Each stage logs ``[stage] ...`` and
    ``[stage] done in S s`` on the logger ``gautoao.<stage>``."""
    resolve(cfg, registry)
    order = [s for s in STAGES if s in cfg.stages]
    ctx = RunContext(cfg, registry, Path(run_dir), resume=resume)
    check_output_dir(ctx.run_dir, RUN_ENTRIES, "run")
    make_dir(ctx.run_dir)
    with folder_lock(ctx.run_dir):
        _preflight(ctx, order)  # every refusal a stage can know of before the config is written
        try:
            atomic_write_bytes(ctx.run_dir / "config.yaml", yaml.safe_dump(to_dict(cfg), sort_keys=False).encode())
            log.debug(f"run folder {ctx.run_dir}: stages {', '.join(order)}, resolved config in config.yaml")
            _run_stages(ctx, order)
        except OSError as exc:  # a file of the run is not what it should be, or the disk refuses
            where = exc.filename2 or exc.filename or ctx.run_dir  # a rename names its target second
            raise FolderError(f"{where}: {exc.strerror or exc}; fix or remove it (or free disk space) and re-run "
                              "(--debug shows where)") from exc
    return ctx


def _preflight(ctx: RunContext, order: Sequence[str]) -> None:
    if "capture" in order and ctx.cfg.capture.input is None:
        from .stages import check_capture_output

        check_capture_output(ctx)


def _run_stages(ctx: RunContext, order: Sequence[str]) -> None:
    for name in order:
        fn = _stage_fn(name)
        stage_log = get_logger(f"gautoao.{name}")
        t0 = time.perf_counter()
        stage_log.info("...")
        fn(ctx)
        ctx.timings[name] = round(time.perf_counter() - t0, 3)
        stage_log.info(f"done in {ctx.timings[name]:.1f} s")
        _write_run_json(ctx, order)
        log.debug(f"{RunRecord.FILE} records {name}")


#: Version of the run.json layout; readers refuse a newer one.
RUN_SCHEMA_VERSION = 1


class RunRecord(StageRecord):
    """run.json: what has been run in a run folder, with which code and config."""

    model_config = ConfigDict(extra="ignore")  # run.json is rewritten after every stage, never refused for a key
    FILE: ClassVar[str] = "run.json"
    SCHEMA: ClassVar[int] = RUN_SCHEMA_VERSION
    REBUILD: ClassVar[str] = "delete the run folder to start it afresh"

    schema_version: int = Field(default=RUN_SCHEMA_VERSION, description="Layout version of this file.")
    gautoao: str = Field(description="gautoao version that wrote the file.")
    stages: list[str] = Field(default_factory=list, description="Stages of the last invocation, in order.")
    timings_s: dict[str, float] = Field(default_factory=dict, description=(
        "Every stage finished in this folder with this config -> seconds."))
    config_sha256: str | None = Field(default=None, description="config_digest() of the config the stages ran with.")
    capture_sha256: str | None = Field(default=None, description=(
        "capture_digest() of the capture folder the stages read (None before it has a transforms.json)."))

    def complete(self, stages: list[str]) -> bool:
        """Whether every one of ``stages`` has finished here."""
        return all(s in self.timings_s for s in stages)


def config_digest(cfg: RunConfig) -> str:
    """SHA-256 of the config as given, without ``stages`` (running stages one at a time is one config)."""
    import hashlib

    data = cfg.model_dump(mode="json", exclude={"stages"})
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


def read_run_record(run_dir: str | Path) -> RunRecord | None:
    """The folder's run.json (None when absent). Raises GautoaoError when it is unreadable or newer."""
    path = Path(run_dir) / RunRecord.FILE
    return RunRecord.read(path) if path.exists() else None


def _write_run_json(ctx: RunContext, order: Sequence[str]) -> None:
    from . import __version__

    digest = config_digest(ctx.cfg)
    try:
        prev = read_run_record(ctx.run_dir)
    except GautoaoError:
        prev = None  # a damaged record of earlier timings is replaced, not a reason to fail the run
    timings = {**(prev.timings_s if prev is not None and prev.config_sha256 == digest else {}), **ctx.timings}
    from .capture import capture_digest

    rec = RunRecord(gautoao=__version__, stages=list(order), timings_s=timings, config_sha256=digest,
                    capture_sha256=capture_digest(ctx.capture_dir))
    rec.write(ctx.run_dir / RunRecord.FILE)
