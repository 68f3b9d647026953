"""Validate a capture folder or a run folder without running anything (``gautoao check PATH``).

Every problem found is listed with its fix, not only the first. A capture is checked by the
strict reader's own validator (:func:`gautoao_core.capture.inspect_capture`, images decoded); a
run folder adds its ``config.yaml`` (parsed and every plugin's options validated), ``run.json``,
the capture it used and the files of each stage that finished (scene, results).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .capture import SIDECAR, TRANSFORMS, Capture, inspect_capture, json_or_problem
from .errors import GautoaoError
from .findings import Findings, Problem

CONFIG_NAME = "config.yaml"
RUN_JSON = "run.json"


@dataclass
class CheckReport:
    """What ``check_path`` found: the folder's kind, its problems, and a summary of what is there."""

    path: Path
    kind: str  # "capture", "run" or "unknown"
    problems: list[Problem] = field(default_factory=list)
    summary: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems


def check_path(path: str | Path, registry: Any) -> CheckReport:
    """Check ``path`` as a capture folder (it holds transforms.json) or a run folder (config.yaml, run.json)."""
    p = Path(path)
    if (p / TRANSFORMS).exists() or (p / SIDECAR).exists():
        return check_capture(p)
    if (p / CONFIG_NAME).exists() or (p / RUN_JSON).exists():
        return check_run(p, registry)
    what = (f"{p}: no such folder" if not p.is_dir() else
            f"{p}: neither a capture folder ({TRANSFORMS}) nor a run folder ({CONFIG_NAME}, {RUN_JSON})")
    return CheckReport(p, "unknown", [Problem(what, "give a capture folder, or a run folder written by gautoao run")])


def check_capture(root: str | Path) -> CheckReport:
    return _capture_report(Path(root))[0]


def _capture_report(root: Path) -> tuple[CheckReport, Capture | None]:
    cap, problems = inspect_capture(root, verify="full")
    report = CheckReport(root, "capture", list(problems))
    if cap is not None:
        report.summary.append(_describe(cap))
        if cap.uncommitted:
            report.summary.append(f"{SIDECAR} holds {cap.uncommitted} record beyond the last frame (a capture "
                                  "interrupted mid-frame); it is ignored, and --resume removes it")
    return report, cap


def _describe(cap: Capture) -> str:
    k = cap.intrinsics
    bits = [f"{len(cap)} frames {k.width}x{k.height}",
            "arm poses" if cap.has_arm_poses else "poses from transforms.json (no arm data)"]
    if cap.ground_truth is not None:
        bits.append(f"labels ({len(cap.ground_truth.parts)} parts, {len(cap.ground_truth.tasks)} tasks)")
    return f"capture {cap.root}: " + ", ".join(bits)


def check_run(root: str | Path, registry: Any) -> CheckReport:
    from .config import resolve_path

    root = Path(root)
    found = Findings(collect=True)
    report = CheckReport(root, "run")
    cfg = _run_config(root, registry, found)
    done = _finished_stages(root, found)
    report.summary.append(f"run {root}: stages finished: {', '.join(done) or 'none'}")
    cap = None
    if cfg is not None:
        cap_dir = resolve_path(cfg, cfg.capture.input) or root / "capture"
        if cap_dir.is_dir():
            sub, cap = _capture_report(cap_dir)
            found.extend(sub.problems)
            report.summary += sub.summary
            cap = cap if sub.ok else None  # a partly read capture would misreport the scene's frames
        elif done:
            found.add(f"{cap_dir}: the run's capture folder is missing",
                      "copy the capture along with the run folder, or set capture.input in config.yaml to where it is")
    if "reconstruct" in done:
        _check_scene(root / "scene", cap, found)
    if "query" in done:
        _check_results(root / "results", found)
    report.problems = found.problems
    return report


def _run_config(root: Path, registry: Any, found: Findings) -> Any:
    """The run's config (None if it does not load); every invalid option is one problem."""
    from .config import load_config, resolve

    path = root / CONFIG_NAME
    if not path.exists():
        found.add(f"{path} is missing", "a run folder gets it from gautoao run; re-run the config into a new --out")
        return None
    fix = f"correct the value in {path} (or the config it came from) and re-run"
    try:
        cfg = load_config(path)
    except GautoaoError as exc:
        _each_line(exc, path, found, fix)
        return None
    try:
        resolve(cfg, registry)
    except GautoaoError as exc:
        _each_line(exc, path, found, fix)
    return cfg


def _each_line(exc: GautoaoError, path: Path, found: Findings, fix: str) -> None:
    """A config error lists one invalid value per indented line after its first: one problem each."""
    lines = str(exc).splitlines()
    if len(lines) > 1:
        items = [f"{path}: {line.strip()}" for line in lines[1:]]
    else:  # one invalid value comes on the head's line ("invalid config: KEY: why"), anything else as it is
        head, sep, rest = lines[0].partition("invalid config: ")
        items = [f"{path}: {rest}" if sep and not head else lines[0]]
    for item in items:
        found.add(item, fix)


def _finished_stages(root: Path, found: Findings) -> list[str]:
    """Stages that finished, from run.json (``timings_s`` gets an entry as each one ends)."""
    from .config import STAGES

    fix = f"re-run the stages: gautoao run {root / CONFIG_NAME} --out {root} --resume"
    data = json_or_problem(root / RUN_JSON, found, fix)
    if data is None:
        return []
    timings = data.get("timings_s") if isinstance(data, dict) else None
    if not isinstance(timings, dict) or not isinstance(data.get("stages"), list):
        found.add(f"{root / RUN_JSON}: expected an object with 'stages' (a list) and 'timings_s' (an object)", fix)
        return []
    return [s for s in STAGES if s in timings]


def _check_scene(scene_dir: Path, cap: Capture | None, found: Findings) -> None:
    """The reconstruct stage's files read, and agree with each other and with the capture."""
    from .reconstruct.scene import META_NAME, load_scene

    fix = "re-run the reconstruct stage (gautoao run CONFIG --out RUN --resume) or copy the scene folder again"
    if not (scene_dir / META_NAME).exists():
        found.add(f"{scene_dir / META_NAME} is missing", fix)
        return
    try:
        scene = load_scene(scene_dir)
    except GautoaoError as exc:
        found.add(str(exc), fix)
        return
    meta = scene.meta
    n = meta.n_gaussians
    if n is not None and n != len(scene.model):
        found.add(f"{scene_dir / META_NAME}: n_gaussians is {n} but the PLY has {len(scene.model)} Gaussians; "
                  "the files are from different runs", fix)
    if cap is not None:
        names = {f.name for f in cap.frames}
        unknown = [name for name in meta.frames_used if name not in names]
        if unknown:
            found.add(f"{scene_dir / META_NAME}: frames_used lists {unknown[:3]} that the capture {cap.root} does not "
                      "have; the scene was built from another capture", fix)


def _check_results(results_dir: Path, found: Findings) -> None:
    from .query.result import RESULT_FILE, ResultRecord

    fix = "re-run the query: gautoao query RUN"
    files = sorted(results_dir.glob(f"*/{RESULT_FILE}"))
    if not files:
        found.add(f"{results_dir}: no result.json although the query stage finished", fix)
    for path in files:
        data = json_or_problem(path, found, fix)
        if data is None:
            continue
        try:
            ResultRecord.from_data(data, path)
        except GautoaoError as exc:
            found.add(str(exc), fix)
