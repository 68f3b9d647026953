"""Calibration records of the confidence (query/confidence.py) on the simulated benchmark, and the fit.

``collect`` builds, per object and corruption strength, the evaluation's run (held-out views as in
docs/evaluation.md) and two thinned variants of it that share its capture and preprocessing (the
preprocess folder is copied, so no frame is processed twice), each refitted:

* ``full``: every training frame;
* ``quarter``: every fourth training frame;
* ``one-side``: the training frames whose camera lies within :data:`ONE_SIDE_DEG` of azimuth (about
  E's z axis, the wrist axis) from the first frame's: the part is seen from one side only.

Each run is evaluated in both query modes on its labelled tasks (one record per task: the
confidence features and the localisation hit of every held-out view). Records with the object
phrase of another object of the library (with the task's own part, and with a part of that other
object) are added with every hit false: the object named is not the one held, so no answer is right.

``fit`` fits the logistic model per mode on the records of some objects and reports the reliability
table and the expected calibration error on the records of the others.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..capture import atomic_write_json, read_capture
from ..errors import GautoaoError
from ..logs import detail, get_logger
from ..query.confidence import FEATURES, ConfidenceModel, expected_calibration_error, fit_logistic, reliability

log = get_logger("gautoao.confidence")

VARIANTS = ("full", "quarter", "one-side")
#: Azimuth window (deg) of the one-side variant's training frames.
ONE_SIDE_DEG = 80.0
RECORDS = "confidence_records.json"


def azimuths(T_E_C: np.ndarray) -> np.ndarray:
    """(V,) degrees: the camera centres' azimuth about E's z axis."""
    c = np.asarray(T_E_C)[:, :3, 3]
    return np.degrees(np.arctan2(c[:, 1], c[:, 0]))


def variant_drops(T_E_C: np.ndarray, train: Sequence[int], variant: str) -> list[int]:
    """The training frames a variant leaves out."""
    train = list(train)
    if variant == "full":
        return []
    if variant == "quarter":
        return [i for k, i in enumerate(train) if k % 4 != 0]
    if variant == "one-side":
        az = azimuths(T_E_C)
        off = (az[train] - az[train[0]] + 180.0) % 360.0 - 180.0
        return [i for i, d in zip(train, off, strict=True) if not 0.0 <= d <= ONE_SIDE_DEG]
    raise GautoaoError(f"confidence: unknown variant '{variant}' (one of {list(VARIANTS)})")


def drop_frames(preprocess_dir: Path, indices: Sequence[int], reason: str) -> None:
    """Mark frames unused in frames.json so the reconstruct stage does not fit on them."""
    path = preprocess_dir / "frames.json"
    meta = json.loads(path.read_text())
    for f in meta["frames"]:
        if int(f["index"]) in set(indices) and f.get("used", True):
            f["used"] = False
            f["reason"] = reason
    atomic_write_json(path, meta)


def _records(evals: list[Any], **tags: Any) -> list[dict[str, Any]]:
    return [{**tags, "mode": e.mode, "task": e.task, "part": e.part, "kind": "true",
             "p": e.confidence.get("p"), "features": e.confidence.get("features", {}),
             "hits": [bool(v["hit"]) for v in e.views]} for e in evals]


def wrong_object_records(sc: Any, cfg: Any, world: Any, obj: str, n_views: int, tags: dict[str, Any],
                         others: int = 2) -> list[dict[str, Any]]:
    """Records of queries whose object phrase names another object of the library (all hits false)."""
    from ..errors import GautoaoError

    if world.object_info is None:
        raise GautoaoError(f"the evaluation world '{world.name}' describes no objects; wrong-object queries need it")
    names_all = list(world.objects())
    from ..query.answer import run_query

    here = world.object_info(obj)
    own_part = here.tasks[0].part
    names = [n for n in names_all if n != obj]
    start = names_all.index(obj)
    out = []
    for other in [names[(start + k * 5) % len(names)] for k in range(others)]:
        info = world.object_info(other)
        vocab = {v.lower() for v in here.parts.values()}
        theirs = [t.part for t in info.tasks if t.part.lower() not in vocab][:1]
        for part in [own_part, *theirs]:
            for mode in ("gautoao", "langsplat"):
                res = run_query(sc, str(info.phrase), part, cfg.query, mode=mode)
                c = res.info["confidence"]
                out.append({**tags, "mode": mode, "task": f"({other}) {part}", "part": part, "kind": "wrong-object",
                            "p": c["p"], "features": c["features"], "hits": [False] * n_views})
    return out


def variant_dir(root: Path, strength: str, variant: str) -> Path:
    """``root/<strength>`` for the full variant (the folder ``gautoao eval`` builds), else ``root/<strength>-<variant>``."""
    return root / (strength if variant == "full" else f"{strength}-{variant}")


def collect_object(data: dict[str, Any], registry: Any, root: Path, obj: str, strength: str, *, every: int,
                   variants: Sequence[str] = VARIANTS, world: str | None = None) -> list[dict[str, Any]]:
    """Build (or reuse) and evaluate every variant of one (object, strength) under ``root`` (the
    object's folder); returns its records. data: the run config (a mapping) with ``capture.input`` set;
    world: the evaluation world the object comes from (None: the only installed one)."""
    from ..config import load_config, resolve
    from ..pipeline import run_pipeline
    from ..query.evaluate import evaluate_run, held_out, mark_held_out
    from ..query.stage import scene_context

    cap = read_capture(Path(data["capture"]["input"]), verify="none")
    views = held_out(len(cap), every)
    train = [i for i in range(len(cap)) if i not in set(views)]
    T_E_C = np.stack([np.asarray(f.T_E_C) for f in cap.frames])
    full = variant_dir(root, strength, "full")
    if not (full / "preprocess" / "frames.json").exists():
        with detail():  # the stages' own lines show at -v
            run_pipeline(load_config(data={**data, "stages": ["preprocess"]}), registry, full)
        mark_held_out(full / "preprocess", views)
    out: list[dict[str, Any]] = []
    for variant in variants:
        run_dir = variant_dir(root, strength, variant)
        if variant != "full" and not (run_dir / "preprocess").exists():
            shutil.copytree(full / "preprocess", run_dir / "preprocess")
            drop_frames(run_dir / "preprocess", variant_drops(T_E_C, train, variant), f"left out ({variant} variant)")
        cfg = load_config(data={**data, "stages": ["reconstruct"]})
        if not (run_dir / "scene" / "point_cloud.ply").exists():
            with detail():
                run_pipeline(cfg, registry, run_dir)
        resolve(cfg, registry, stages=["preprocess", "reconstruct", "query"])
        tags = {"object": obj, "strength": strength, "variant": variant}
        evals = evaluate_run(run_dir, cfg, registry, views)
        recs = _records([e for lst in evals.values() for e in lst], **tags)
        sc = scene_context(run_dir / "scene", Path(data["capture"]["input"]), registry, cfg.preprocess.clip,
                           cfg.reconstruct.splatter, cfg.query)
        recs += wrong_object_records(sc, cfg, registry.world(world), obj, len(views), tags)
        hit = [np.mean(r["hits"]) for r in recs if r["kind"] == "true" and r["hits"]]
        log.info(f"{obj} / {strength} / {variant}: {len(recs)} records, true-phrase hit rate "
                 f"{100 * float(np.mean(hit)) if hit else float('nan'):.0f}%")
        out += recs
    return out


# ----------------------------------------------------------------------------- fit and report
def load_records(paths: Sequence[Path]) -> list[dict[str, Any]]:
    """Records from record files or folders holding :data:`RECORDS`."""
    out: list[dict[str, Any]] = []
    for p in paths:
        f = p / RECORDS if p.is_dir() else p
        if not f.exists():
            raise GautoaoError(f"{f}: no confidence records; collect them with `gautoao confidence collect --out {p}`")
        out += json.loads(f.read_text())["records"]
    return out


def view_rows(records: Sequence[dict[str, Any]], mode: str) -> tuple[np.ndarray, np.ndarray]:
    """(X (R, len(FEATURES)), y (R,)) with one row per held-out view of every record of ``mode``."""
    X, y = [], []
    for r in records:
        if r["mode"] != mode:
            continue
        for h in r["hits"]:
            X.append([float(r["features"][k]) for k in FEATURES])
            y.append(float(h))
    return np.asarray(X, np.float64).reshape(-1, len(FEATURES)), np.asarray(y, np.float64)


def fit_model(records: Sequence[dict[str, Any]], l2: float = 1e-3, meta: dict[str, Any] | None = None) -> ConfidenceModel:
    """The logistic model per mode fitted on ``records``."""
    weights: dict[str, dict[str, float]] = {}
    for mode in sorted({r["mode"] for r in records}):
        X, y = view_rows(records, mode)
        if len(y) < 2 * len(FEATURES):
            raise GautoaoError(f"confidence fit: only {len(y)} view records for mode '{mode}'; collect more")
        w = fit_logistic(X, y, l2)
        weights[mode] = {"bias": float(w[0]), **{k: float(v) for k, v in zip(FEATURES, w[1:], strict=True)}}
    return ConfidenceModel(weights, dict(meta or {}))


def calibration_report(model: ConfidenceModel, records: Sequence[dict[str, Any]], bins: int = 10) -> dict[str, Any]:
    """Per mode and over both: ECE, the reliability table, and how many views and records it covers."""
    out: dict[str, Any] = {}
    ps, ys = [], []
    for mode in sorted({r["mode"] for r in records}):
        X, y = view_rows(records, mode)
        p = np.array([model.predict(dict(zip(FEATURES, row, strict=True)), mode) for row in X])
        out[mode] = {"ece": expected_calibration_error(p, y, bins), "views": int(len(y)),
                     "accuracy": float(y.mean()) if len(y) else float("nan"),
                     "mean_confidence": float(p.mean()) if len(p) else float("nan"), "reliability": reliability(p, y, bins)}
        ps.append(p)
        ys.append(y)
    p_all, y_all = np.concatenate(ps), np.concatenate(ys)
    out["all"] = {"ece": expected_calibration_error(p_all, y_all, bins), "views": int(len(y_all)),
                  "accuracy": float(y_all.mean()), "mean_confidence": float(p_all.mean()),
                  "reliability": reliability(p_all, y_all, bins)}
    true = [r for r in records if r["kind"] == "true"]
    if true and len(true) < len(records):  # without the queries that name another object (easy zeros)
        out["all, own object only"] = calibration_report(model, true, bins)["all"]
    return out


def report_markdown(report: dict[str, Any], fit_objects: Sequence[str], test_objects: Sequence[str]) -> str:
    """The reliability tables and ECEs as Markdown."""
    lines = [f"Fitted on {', '.join(fit_objects)}; evaluated on {', '.join(test_objects)} (held-out objects).", "",
             "| mode | held-out views | accuracy | mean confidence | ECE |", "|---|---|---|---|---|"]
    for mode, v in report.items():
        lines.append(f"| {mode} | {v['views']} | {100 * v['accuracy']:.1f}% | {100 * v['mean_confidence']:.1f}% | "
                     f"{v['ece']:.3f} |")
    lines += ["", "Reliability (both modes, held-out objects):", "", "| confidence bin | views | mean confidence | accuracy |",
              "|---|---|---|---|"]
    for b in report["all"]["reliability"]:
        lines.append(f"| {b['lo']:.1f}-{b['hi']:.1f} | {b['n']} | {100 * b['confidence']:.1f}% | {100 * b['accuracy']:.1f}% |")
    return "\n".join(lines) + "\n"
