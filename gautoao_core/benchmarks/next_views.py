"""Next best views, measured: K suggested views against K random and K evenly spaced ones.

Per simulated object and seed: a sparse capture of 12 frames (6 wrist angles at the two tilts of
the demo trajectory), plus 6 test frames at a tilt the arm never uses otherwise (held out of every
fit, used only to score). The sparse run is built and answers every labelled task; the task it
is least sure of is the one measured, and three copies of the capture get K more views each
through ``gautoao capture --resume --views``:

* ``suggested``: the views ``gautoao suggest-views`` gives for that task (query/next_views.py);
* ``random``: K of the same candidate poses drawn at random (seeded);
* ``even``: K wrist angles evenly spaced around the turn, midway between the sparse ones, at
  alternating tilts.

Each copy is preprocessed (its sparse frames come from the copied cache) and refitted; the
task's part mIoU (GauTOAO mode, LangSplat's 2D protocol on the test frames) and its confidence
are reported before and after, with the part's mean labelled pixels in the test frames (below a few dozen
its mIoU cannot tell views apart). Sizes are cut down to fit a shared 2-core machine (:data:`SMALL`).

``gautoao bench next_views`` runs the default set; ``python -m gautoao_core.benchmarks.next_views
--objects ... --seeds ... --out DIR`` any other.
"""

from __future__ import annotations

import argparse
import copy
import json
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..logs import cli_logging, detail, get_logger

log = get_logger("gautoao.bench.next_views")
OBJECTS = ("mug", "hammer", "knife", "screwdriver")
SEEDS = (0, 1, 2)
STRATEGIES = ("suggested", "random", "even")
K = 6
#: The cut-down capture and fit of the measurement (as the smoke tests').
SMALL = ["capture.camera.width=96", "capture.camera.height=72", "capture.trajectory.steps=6",
         "reconstruct.iterations=40", "query.heatmap_views=0"]
#: Tilt (deg) and wrist angles (deg, relative) of the test frames.
TEST_TILT_DEG = 12.5
TEST_WRIST_DEG = (-135.0, -75.0, -15.0, 45.0, 105.0, 165.0)


def _config(obj: str, seed: int, overrides: Sequence[str]) -> dict[str, Any]:
    from ..batch.config import base_data
    from ..config import apply_overrides

    return apply_overrides(base_data(None), [*SMALL, f"capture.camera.object={obj}", f"capture.camera.seed={seed}",
                                             f"capture.arm.seed={seed}", f"seed={seed}", *overrides])


def turned_joints(cfg: Any, registry: Any, n_joints: int) -> tuple[int, int]:
    """(wrist, tilt): the joint the configured arm plugin turns the object with (``Arm.wrist_joint``)
    and the trajectory's ``tilt_joint``; a GautoaoError when either is missing or not one of the
    arm's ``n_joints`` joints."""
    from ..errors import GautoaoError

    ref = cfg.capture.arm
    wrist = getattr(ref.create(registry), "wrist_joint", None)
    tilt = cfg.capture.trajectory.tilt_joint
    if not isinstance(wrist, int) or not 0 <= wrist < n_joints:
        raise GautoaoError(f"bench next_views: arm plugin '{ref.plugin}' gives wrist_joint {wrist!r}, not one of its "
                           f"{n_joints} joints; set wrist_joint on its Arm class (gautoao_core.interfaces.Arm)")
    if tilt is None or not 0 <= tilt < n_joints or tilt == wrist:
        raise GautoaoError(f"bench next_views: capture.trajectory.tilt_joint is {tilt!r}; the test views need a tilt "
                           f"joint other than the wrist ({wrist}), one of the arm's {n_joints} joints")
    return wrist, tilt


def _relative_poses(q0: np.ndarray, wrist: int, tilt_joint: int, pairs: Sequence[tuple[float, float]]) -> list[list[float]]:
    out = []
    for w, t in pairs:
        q = np.array(q0, np.float64)
        q[wrist] += np.radians(w)
        q[tilt_joint] += np.radians(t)
        out.append(q.tolist())
    return out


def _views_file(path: Path, joints: Sequence[Sequence[float]]) -> Path:
    from ..capture import atomic_write_json
    from ..query.next_views import views_document

    atomic_write_json(path, views_document([{"joints": list(map(float, q))} for q in joints]))
    return path


def _capture(cfg_path: Path, cap_dir: Path, views: Path | None) -> None:
    from ..cli import main

    argv = ["capture", str(cfg_path), "--out", str(cap_dir)]
    if views is not None:
        argv += ["--resume", "--views", str(views)]
    if main(argv) != 0:
        raise RuntimeError(f"capture into {cap_dir} failed")


def _build(data: dict[str, Any], registry: Any, run_dir: Path, cap_dir: Path, test: list[int],
           cache_from: Path | None) -> None:
    from ..config import load_config
    from ..pipeline import run_pipeline
    from ..query.evaluate import mark_held_out

    if (run_dir / "scene" / "point_cloud.ply").exists():
        return  # built by an earlier, interrupted measurement
    d = copy.deepcopy(data)
    d["capture"]["input"] = str(cap_dir)
    if cache_from is not None and not (run_dir / "preprocess").exists():
        shutil.copytree(cache_from / "preprocess", run_dir / "preprocess")  # the per-frame cache of the sparse run
    with detail():  # the stages' own lines show at -v
        run_pipeline(load_config(data={**d, "stages": ["preprocess"]}), registry, run_dir)
        mark_held_out(run_dir / "preprocess", test)
        run_pipeline(load_config(data={**d, "stages": ["reconstruct"]}), registry, run_dir)


def _score(data: dict[str, Any], registry: Any, run_dir: Path, cap_dir: Path, test: list[int], task: str
           ) -> dict[str, Any]:
    from ..config import load_config, resolve
    from ..query.evaluate import evaluate_run, summarise_tasks

    d = copy.deepcopy(data)
    d["capture"]["input"] = str(cap_dir)
    cfg = load_config(data={**d, "stages": ["query"]})
    resolve(cfg, registry, stages=["preprocess", "reconstruct", "query"])
    ev = [e for e in evaluate_run(run_dir, cfg, registry, test, modes=("gautoao",))["gautoao"] if e.task == task]
    s = summarise_tasks(ev)
    return {"part": ev[0].part, "miou": float(s["miou"]), "accuracy": float(s["accuracy"]),
            "confidence": float(ev[0].confidence["p"])}


def part_pixels(cap_dir: Path, frames: Sequence[int], part: str) -> float:
    """Mean count of the pixels labelled ``part`` in the capture's ``frames``: below a few dozen the
    part mIoU of those frames cannot tell views apart (one pixel is several points of IoU)."""
    from ..capture import read_capture
    from ..query.evaluate import part_ids
    from ..truth import GroundTruthInfo

    cap = read_capture(cap_dir, verify="none")
    ids = part_ids(cap.ground_truth or GroundTruthInfo(), part)
    counts = [int(np.isin(lab, ids).sum()) for lab in (cap.load_labels(i) for i in frames) if lab is not None]
    return float(np.mean(counts)) if counts else 0.0


def _strategy_views(name: str, doc: dict[str, Any], cands: list[Any], rng: np.random.Generator, q0: np.ndarray,
                    wrist: int, tilt_joint: int, tilts: Sequence[float], wrist_degs: Sequence[float]) -> list[list[float]]:
    if name == "suggested":
        return [v["joints"] for v in doc["views"]]
    if name == "random":
        return [cands[i].joints.tolist() for i in rng.choice(len(cands), K, replace=False)]
    step = (wrist_degs[-1] - wrist_degs[0]) / max(len(wrist_degs) - 1, 1)
    mids = [w + step / 2 for w in wrist_degs[:-1]] + [wrist_degs[-1] + step / 2]
    return _relative_poses(q0, wrist, tilt_joint, [(mids[k % len(mids)], tilts[k % len(tilts)]) for k in range(K)])


def measure(obj: str, seed: int, out: Path, overrides: Sequence[str] = ()) -> list[dict[str, Any]]:
    """Rows (object, seed, strategy, miou, accuracy, confidence) for one object and seed; 'before' is the sparse run."""
    import yaml

    from ..api import Scene
    from ..capture import committed_frames, read_capture
    from ..config import load_config
    from ..query.next_views import arm_limits, candidates, suggest_for_answer
    from ..registry import load_registry

    registry = load_registry()
    root = out / f"{obj}-seed{seed}"
    root.mkdir(parents=True, exist_ok=True)
    data = _config(obj, seed, overrides)
    cfg_path = root / "config.yaml"
    cfg_path.write_text(yaml.safe_dump({**data, "stages": ["capture"]}))
    cfg = load_config(data=data)
    traj = cfg.capture.trajectory
    tilts = [float(t) for t in traj.tilt_deg]
    wrist_degs = list(np.linspace(traj.wrist_start_deg, traj.wrist_stop_deg, traj.steps))
    base_cap = root / "sparse" / "capture"
    if not (base_cap / "transforms.json").exists():
        _capture(cfg_path, base_cap, None)
        q0 = np.asarray(committed_frames(base_cap)[2]["start_joints"], np.float64)
        wrist, tilt_joint = turned_joints(cfg, registry, len(q0))
        test_joints = _relative_poses(q0, wrist, tilt_joint, [(w, TEST_TILT_DEG) for w in TEST_WRIST_DEG])
        _capture(cfg_path, base_cap, _views_file(root / "test_views.json", test_joints))
    q0 = np.asarray(committed_frames(base_cap)[2]["start_joints"], np.float64)
    wrist, tilt_joint = turned_joints(cfg, registry, len(q0))
    test_joints = json.loads((root / "test_views.json").read_text())["views"]
    n_sparse = len(read_capture(base_cap, verify="none")) - len(test_joints)
    test = list(range(n_sparse, n_sparse + len(test_joints)))
    sparse_run = root / "sparse"
    _build(data, registry, sparse_run, base_cap, test, None)
    scene = Scene.load(sparse_run, registry=registry)
    answers = [scene.answer(None, str(t["task"])) for t in scene.context.tasks]
    ans = min(answers, key=lambda a: a.confidence)  # the views are for the task the sparse scene is least sure of
    task = ans.task
    rows = [{"object": obj, "seed": seed, "strategy": "before", "frames": n_sparse, "task": task,
             **_score(data, registry, sparse_run, base_cap, test, task)}]
    rows[0]["part_px"] = part_pixels(base_cap, test, str(rows[0]["part"]))
    log.info(f"{obj} seed {seed} before: {rows[-1]}")
    doc = suggest_for_answer(scene, ans, K)
    cap = read_capture(base_cap, verify="none")
    fit = [i for i in range(len(cap)) if i not in test]
    cands = candidates(np.stack([np.asarray(cap.frames[i].T_W_E) for i in fit]),
                       np.stack([np.asarray(cap.frames[i].joints) for i in fit]), np.asarray(cap.T_W_C),
                       arm_limits(scene.config, registry, len(q0)))
    rng = np.random.default_rng([seed, 27])
    for name in STRATEGIES:
        run_dir = root / name
        cap_dir = run_dir / "capture"
        if not (cap_dir / "transforms.json").exists():
            shutil.copytree(base_cap, cap_dir)
            added = _strategy_views(name, doc, cands, rng, q0, wrist, tilt_joint, tilts, wrist_degs)
            _capture(cfg_path, cap_dir, _views_file(root / f"{name}_views.json", [v["joints"] for v in test_joints] + added))
        _build(data, registry, run_dir, cap_dir, test, sparse_run)
        rows.append({"object": obj, "seed": seed, "strategy": name, "frames": n_sparse + K, "task": task,
                     **_score(data, registry, run_dir, cap_dir, test, task)})
        log.info(f"{obj} seed {seed} {name}: {rows[-1]}")
    return rows


def table(rows: list[dict[str, Any]]) -> str:
    """Mean part mIoU and confidence per strategy (over objects and seeds), and per object."""
    order = ["before", *STRATEGIES]
    lines = ["| strategy | frames | part mIoU | loc. acc. | confidence | runs |", "|---|---|---|---|---|---|"]
    for s in order:
        r = [x for x in rows if x["strategy"] == s]
        if r:
            lines.append(f"| {s} | {r[0]['frames']} | {np.mean([x['miou'] for x in r]):.1f} | "
                         f"{np.mean([x['accuracy'] for x in r]):.1f} | {np.mean([x['confidence'] for x in r]):.2f} | {len(r)} |")
    objs = list(dict.fromkeys(x["object"] for x in rows))
    lines += ["", "| object | part px | " + " | ".join(f"{s} mIoU / conf." for s in order) + " |",
              "|---|---|" + "---|" * len(order)]
    for o in objs:
        px = [x["part_px"] for x in rows if x["object"] == o and "part_px" in x]
        cells = [f"{np.mean(px):.0f}" if px else "-"]
        for s in order:
            r = [x for x in rows if x["object"] == o and x["strategy"] == s]
            cells.append(f"{np.mean([x['miou'] for x in r]):.1f} / {np.mean([x['confidence'] for x in r]):.2f}" if r else "-")
        lines.append(f"| {o} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def run_all(objects: Sequence[str], seeds: Sequence[int], out: Path,
            overrides: Sequence[str] = ()) -> list[dict[str, Any]]:
    from ..capture import atomic_write_json

    rows: list[dict[str, Any]] = []
    for seed in seeds:
        for obj in objects:
            rows += measure(obj, seed, out, overrides)
            atomic_write_json(out / "next_views.json", {"small": SMALL, "k": K, "rows": rows})
    (out / "next_views.md").write_text(table(rows))
    return rows


def run(json: bool = False, quick: bool = False) -> list[dict[str, Any]]:
    """``gautoao bench next_views``: the default objects and seeds (``--quick``: one object, one seed)."""
    from ..commands._common import default_run_dir

    out = default_run_dir("bench-next-views")
    rows = run_all(OBJECTS[:1] if quick else OBJECTS, SEEDS[:1] if quick else SEEDS, out)
    if not json:
        print(table(rows), end="")
        print(f"saved: {out / 'next_views.json'}")
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m gautoao_core.benchmarks.next_views", description=__doc__.split("\n\n")[0])
    p.add_argument("--objects", nargs="+", default=list(OBJECTS))
    p.add_argument("--seeds", nargs="+", type=int, default=list(SEEDS))
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("-o", "--override", action="append", default=[], metavar="KEY=VALUE")
    args = p.parse_args(argv)
    with cli_logging():  # run as a script: its progress lines on stderr, as under `gautoao bench`
        rows = run_all(args.objects, args.seeds, args.out, args.override)
    print(table(rows), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
