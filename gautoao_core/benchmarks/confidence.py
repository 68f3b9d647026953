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

``fit`` fits the model per mode (query/confidence.py: the gate on every record, the part model on
the own-object ones) and reports the expected calibration error and the reliability table on
objects it was not fitted on: leave-one-object-out, or a given set of test objects.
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
from ..query.confidence import ConfidenceModel, expected_calibration_error, fit_logistic_monotone, reliability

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


#: The features of the gate (does the object phrase name the object held?) and of the part model
#: (is the answer right when it does?), query/confidence.py.
GATE_FEATURES: tuple[str, ...] = ("object", "margin")
PART_FEATURES: tuple[str, ...] = ("margin", "contrast", "object", "views", "spread")
#: Features whose weight is kept >= 0: more of that evidence never lowers the confidence.
MONOTONE = frozenset({"margin", "contrast", "object", "views", "spread", "pixels"})


def view_rows(records: Sequence[dict[str, Any]], features: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """(X (R, len(features)), hits (R,)) with one row per held-out view of every record."""
    y = np.array([float(h) for r in records for h in r["hits"]], np.float64)
    X = np.array([[float(r["features"][k]) for k in features] for r in records for _ in r["hits"]], np.float64)
    return X.reshape(len(y), len(features)), y


def _regression(X: np.ndarray, y: np.ndarray, features: Sequence[str], l2: float) -> dict[str, float]:
    w = fit_logistic_monotone(X, y, np.array([k in MONOTONE for k in features]), l2)
    return {"bias": float(w[0]), **{k: float(v) for k, v in zip(features, w[1:], strict=True)}}


def fit_model(records: Sequence[dict[str, Any]], gate: Sequence[str] = GATE_FEATURES,
              part: Sequence[str] = PART_FEATURES, l2: float = 1e-3, meta: dict[str, Any] | None = None) -> ConfidenceModel:
    """Per mode, the gate fitted on every record (own object or not) and the part model on the
    records whose object phrase names the object held (query/confidence.py)."""
    weights: dict[str, dict[str, dict[str, float]]] = {}
    for mode in sorted({r["mode"] for r in records}):
        recs = [r for r in records if r["mode"] == mode]
        own = [r for r in recs if r["kind"] == "true"]
        if len(own) == len(recs):
            raise GautoaoError(f"confidence fit: mode '{mode}' has no record naming another object; the gate needs "
                               "them (`gautoao confidence collect` adds them)")
        Xg, _ = view_rows(recs, gate)
        yg = np.array([float(r["kind"] == "true") for r in recs for _ in r["hits"]])
        Xp, yp = view_rows(own, part)
        if len(yp) < 4 * (len(part) + 1) or yp.min() == yp.max():
            raise GautoaoError(f"confidence fit: {len(yp)} own-object views for mode '{mode}', "
                               f"{int(yp.sum())} hits; collect more")
        weights[mode] = {"gate": _regression(Xg, yg, gate, l2), "part": _regression(Xp, yp, part, l2)}
    return ConfidenceModel(weights, dict(meta or {}))


def predictions(model: ConfidenceModel, records: Sequence[dict[str, Any]]) -> np.ndarray:
    """(R,) the model's probability for every held-out view of ``records`` (in :func:`view_rows`' order)."""
    return np.array([model.predict(r["features"], r["mode"]) for r in records for _ in r["hits"]], np.float64)


def cross_validated(records: Sequence[dict[str, Any]], **fit: Any) -> np.ndarray:
    """(R,) like :func:`predictions`, each object's views scored by the model fitted on the other
    objects' records (leave one object out)."""
    p = np.zeros(sum(len(r["hits"]) for r in records))
    start = np.cumsum([0] + [len(r["hits"]) for r in records])
    for obj in sorted({r["object"] for r in records}):
        model = fit_model([r for r in records if r["object"] != obj], **fit)
        for k, r in enumerate(records):
            if r["object"] == obj:
                p[start[k]:start[k + 1]] = predictions(model, [r])
    return p


def ece_floor(p: np.ndarray, bins: int = 10, draws: int = 200, seed: int = 0) -> float:
    """The ECE a perfectly calibrated model would still show on this many views: the mean ECE of
    outcomes drawn at the probabilities ``p`` themselves (a finite sample never matches exactly)."""
    rng = np.random.default_rng(seed)
    return float(np.mean([expected_calibration_error(p, (rng.random(len(p)) < p).astype(np.float64), bins)
                          for _ in range(draws)]))


def _summary(p: np.ndarray, y: np.ndarray, bins: int) -> dict[str, Any]:
    return {"ece": expected_calibration_error(p, y, bins), "ece_floor": ece_floor(p, bins), "views": int(len(y)),
            "accuracy": float(y.mean()), "mean_confidence": float(p.mean()), "reliability": reliability(p, y, bins)}


def calibration_report(records: Sequence[dict[str, Any]], p: np.ndarray, bins: int = 10) -> dict[str, Any]:
    """ECE, accuracy, mean confidence and the reliability table of the view probabilities ``p``
    (:func:`predictions` or :func:`cross_validated` of ``records``): per mode and over both, the
    same on the queries whose object phrase names the object held ("own object"), and per strength."""
    _, y = view_rows(records, ())
    tag = {k: np.array([r.get(k) for r in records for _ in r["hits"]]) for k in ("mode", "kind", "strength")}
    own = tag["kind"] == "true"
    everything = np.ones(len(y), bool)
    groups: dict[str, np.ndarray] = {}
    for scope, base in (("", everything), ("own object: ", own)):
        for mode in sorted(set(tag["mode"])):
            groups[scope + mode] = base & (tag["mode"] == mode)
        groups[scope + "all"] = base
    for strength in sorted(set(tag["strength"]) - {None}):
        groups[f"{strength}"] = tag["strength"] == strength
        groups[f"own object: {strength}"] = own & (tag["strength"] == strength)
    return {name: _summary(p[m], y[m], bins) for name, m in groups.items() if m.any()}


def report_markdown(report: dict[str, Any], heading: str) -> str:
    """The ECEs (with :func:`ece_floor`) and the reliability tables (both modes; all queries and own
    object) as Markdown."""
    lines = [heading, "", "| scope | held-out views | accuracy | mean confidence | ECE | ECE if calibrated |",
             "|---|---|---|---|---|---|"]
    for name, v in report.items():
        lines.append(f"| {name} | {v['views']} | {100 * v['accuracy']:.1f}% | {100 * v['mean_confidence']:.1f}% | "
                     f"{v['ece']:.3f} | {v['ece_floor']:.3f} |")
    for name in ("all", "own object: all"):
        rows = report.get(name, {}).get("reliability", [])
        lines += ["", f"| confidence bin ({name}) | " + " | ".join(f"{b['lo']:.1f}-{b['hi']:.1f}" for b in rows) + " |",
                  "|---|" + "---|" * len(rows),
                  "| views | " + " | ".join(str(b["n"]) for b in rows) + " |",
                  "| mean confidence | " + " | ".join(f"{100 * b['confidence']:.1f}%" for b in rows) + " |",
                  "| accuracy | " + " | ".join(f"{100 * b['accuracy']:.1f}%" for b in rows) + " |"]
    return "\n".join(lines) + "\n"
