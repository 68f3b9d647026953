"""The Python API: load a built scene once, answer tasks in memory, run the stages.

::

    from gautoao_core import Scene, run
    run("configs/demo.yaml", "runs/demo")                       # capture -> ... -> query
    scene = Scene.load("runs/demo")                              # Gaussians, features, kNN graph
    ans = scene.answer("a bouquet of sunflowers", "put it into the vase", T_W_E=arm_pose)
    print(ans.part, ans.T_E_O, ans.T_W_O)                        # nothing was written

See docs/python-api.md. Every error is a :class:`~gautoao_core.errors.GautoaoError` subclass. The API
prints nothing: progress goes to the ``gautoao`` logger (``logging.basicConfig(level=logging.INFO)``
shows it; :mod:`gautoao_core.logs`).
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .config import RunConfig, load_config, resolve
from .errors import ConfigError, GautoaoError, ShapeError
from .logs import get_logger
from .pipeline import RunContext, run_pipeline
from .query.answer import SceneContext, run_query, slug, write_result
from .query.confidence import selector_agreement
from .query.engine import QueryResult, QueryScene
from .query.next_views import low_confidence_views
from .query.pose import PartPose, part_pose
from .query.result import ResultRecord
from .query.threads import query_threads
from .types import check_shape

#: The stages :meth:`Scene.load` resolves the config for (capture needs no devices to answer).
_QUERY_STAGES = ["preprocess", "reconstruct", "query"]
_query_log = get_logger("gautoao.query")  # the task lines are the query stage's


@dataclass(frozen=True)
class Answer:
    """One answered (object, task) on a loaded scene. Arrays are numpy; frames as in docs/architecture.md.

    indices: (P,) int64 the part's Gaussians; object_indices: (M,) the object's (GauTOAO mode; all
    Gaussians in LangSplat mode); relevancy: (N,) float32 part relevancy of every Gaussian.
    T_E_O: (4, 4) the part frame in the end-effector frame E. T_W_O: (4, 4) the part frame in the
    robot base W for the ``T_W_E`` given to :meth:`Scene.answer`, None when none was given.
    extents: (3,) metres along x_O, y_O, z_O. confidence: the calibrated probability (0..1) that the
    part is localised right, times the share of the part selectors that agree (query/confidence.py).
    timings: seconds of ``select_s`` (part selection), ``query_s`` (3D query), ``pose_s``, ``total_s``.
    """

    object: str
    task: str
    part: str
    part_source: str
    part_raw: str
    mode: str
    level: str
    indices: np.ndarray
    object_indices: np.ndarray
    relevancy: np.ndarray
    T_E_O: np.ndarray
    T_W_O: np.ndarray | None
    extents: np.ndarray
    confidence: float
    timings: dict[str, float]
    pose: PartPose = field(repr=False)
    query: QueryResult = field(repr=False)

    def to_dict(self) -> dict[str, Any]:
        """The answer as JSON-ready data (the fields of :class:`~.query.result.ResultRecord` it fills)."""
        return {
            "object": self.object, "task": self.task, "part": self.part, "part_source": self.part_source,
            "part_raw": self.part_raw, "mode": self.mode, "level": self.level,
            "T_E_O": self.T_E_O.tolist(), "T_W_O": None if self.T_W_O is None else self.T_W_O.tolist(),
            "extents_m": self.extents.tolist(), "confidence": round(self.confidence, 4),
            "counts": {"gaussians": int(len(self.relevancy)), "object": int(len(self.object_indices)),
                       "part": int(len(self.indices))},
            "timings_s": {k: round(v, 4) for k, v in self.timings.items()},
            "query_info": self.query.info, "pose": self.pose.to_dict(),
        }


class _TextCache:
    """A CLIP feature extractor whose text embeddings are kept in a small LRU (per phrase)."""

    def __init__(self, extractor: Any, size: int) -> None:
        self.extractor = extractor
        self.size = int(size)
        self._cache: OrderedDict[str, np.ndarray] = OrderedDict()

    def embed_text(self, texts: Sequence[str]) -> np.ndarray:
        missing = [t for t in dict.fromkeys(texts) if t not in self._cache]
        if missing:
            for t, e in zip(missing, np.asarray(self.extractor.embed_text(missing), np.float32), strict=True):
                self._cache[t] = e
        for t in texts:
            self._cache.move_to_end(t)
        out = np.stack([self._cache[t] for t in texts])
        while len(self._cache) > max(self.size, len(texts)):
            self._cache.popitem(last=False)
        return out

    def __getattr__(self, name: str) -> Any:  # everything else is the extractor's
        return getattr(self.extractor, name)


def _check_pose(T_W_E: Any) -> np.ndarray | None:
    if T_W_E is None:
        return None
    T = np.asarray(T_W_E, dtype=np.float64)
    check_shape("T_W_E", T, (4, 4))
    if not np.isfinite(T).all():
        raise ShapeError("T_W_E: the arm pose contains NaN or inf")
    return T


class Scene:
    """A built scene, loaded once, that answers (object, task) queries in memory.

    Load it with :meth:`load` (a run folder) or build one with :meth:`from_context`. Per-scene work
    is done at load: the scene files are read and decoded, the kNN graph is built (or read from
    ``scene/knn_graph.npz``), the CLIP features are moved into the subspace they span
    (``query/compress.py``); text embeddings are kept in a small LRU.
    """

    def __init__(self, context: SceneContext, config: RunConfig, registry: Any, *,
                 run_dir: Path | None = None, capture_dir: Path | None = None) -> None:
        self.context = context
        self.config = config
        self.registry = registry
        self.run_dir = run_dir
        self.capture_dir = capture_dir
        self._selectors = [(r.plugin, r.create(registry)) for r in config.query.part_selectors]

    # ------------------------------------------------------------------ loading
    @classmethod
    def load(cls, run_dir: str | Path, *, overrides: Sequence[str] = (), registry: Any = None,
             compress_tolerance: float = 1e-5, text_cache: int = 256) -> Scene:
        """Load the scene of a run folder (``RUN/scene/``, its ``config.yaml`` and capture).

        overrides: ``key=value`` config overrides, as ``-o`` on the CLI (e.g. ``query.mode=langsplat``).
        compress_tolerance: the share of the CLIP features' energy their compression may drop
        (:func:`~gautoao_core.query.compress.compress_clip`); 0 keeps the full features.
        text_cache: how many text embeddings are remembered.

        Raises GautoaoError when the folder or its scene is missing, ConfigError for a bad config.
        """
        run_dir = Path(run_dir)
        if not run_dir.is_dir():
            raise GautoaoError(f"{run_dir}: no such run folder; build one with `gautoao run CONFIG --out {run_dir}`")
        cfg_path = run_dir / "config.yaml"
        cfg = load_config(cfg_path if cfg_path.exists() else None, overrides)
        if registry is None:
            from .registry import load_registry

            registry = load_registry()
        resolve(cfg, registry, stages=_QUERY_STAGES)
        ctx = RunContext(cfg, registry, run_dir)  # the one place that knows where a run's capture is
        scene_dir = ctx.scene_dir if ctx.scene_dir.is_dir() else run_dir
        if not (scene_dir / "point_cloud.ply").exists():
            raise GautoaoError(f"{run_dir}: no built scene (scene/point_cloud.ply); run the reconstruct stage first")
        return cls.from_context(load_context(ctx, scene_dir), cfg, registry, run_dir=run_dir,
                                capture_dir=ctx.capture_dir if ctx.capture_dir.exists() else None,
                                compress_tolerance=compress_tolerance, text_cache=text_cache)

    @classmethod
    def from_context(cls, context: SceneContext, config: RunConfig, registry: Any, *, run_dir: Path | None = None,
                     capture_dir: Path | None = None, compress_tolerance: float = 1e-5,
                     text_cache: int = 256) -> Scene:
        """A Scene around an already loaded :class:`SceneContext` (as :meth:`load` does; a test or a
        benchmark builds the context from arrays)."""
        from .query.compress import compress_clip

        opts = config.query.two_stage
        context.scene.graph(opts.knn, opts.fill_radius_m)
        if context.scene.clip_basis is None:
            compress_clip(context.scene, compress_tolerance)
        if not isinstance(context.clip, _TextCache):
            context.clip = _TextCache(context.clip, text_cache)
        return cls(context, config, registry, run_dir=run_dir, capture_dir=capture_dir)

    # ------------------------------------------------------------------ what the scene holds
    @property
    def gaussians(self) -> QueryScene:
        """The Gaussians (means, quats, scales, opacities, rgb, features) in E."""
        return self.context.scene

    def __len__(self) -> int:
        return len(self.context.scene)

    @property
    def description(self) -> str | None:
        """The object phrase used when :meth:`answer` gets none (config, then the capture's labels)."""
        return self.config.query.object or self.context.description

    @property
    def capture_T_W_E(self) -> np.ndarray | None:
        """(4, 4) the arm pose of the capture's last frame, or None (a scene without its capture)."""
        return self.context.T_W_E

    # ------------------------------------------------------------------ answering
    def answer(self, object: str | None, task: str, *, T_W_E: Any = None, part: str | None = None,
               out: str | Path | None = None) -> Answer:
        """Answer ``task`` on the held ``object`` (None: :attr:`description`).

        T_W_E: (4, 4) the arm's pose now (base <- end-effector); gives :attr:`Answer.T_W_O`, which
        is None without it. part: skip the part selectors and query this part phrase. out: write
        the result folder there (result.json, part.ply, heat maps) and the selectors' exchange log
        (selection_log.jsonl); without it nothing is written.
        """
        res = self._answer(object, task, T_W_E=T_W_E, part=part,
                           log_path=None if out is None else Path(out) / "selection_log.jsonl")
        if out is not None:
            self.save(res, out)
        return res

    def _answer(self, object: str | None, task: str, *, T_W_E: Any, part: str | None,
                log_path: Path | None) -> Answer:
        with query_threads(self.config.query.threads):  # query/threads.py: one thread is faster here
            return self._answer_now(object, task, T_W_E=T_W_E, part=part, log_path=log_path)

    def _answer_now(self, object: str | None, task: str, *, T_W_E: Any, part: str | None,
                    log_path: Path | None) -> Answer:
        from .selection import select_part

        phrase = object or self.description
        if not phrase:
            raise GautoaoError("answer: no object phrase; pass one, set query.object, or use a capture whose "
                               "labels.json has a description")
        if not task or not str(task).strip():
            raise GautoaoError("answer: the task is empty; say what the robot must do, e.g. 'put it into the vase'")
        pose_W_E = _check_pose(T_W_E)
        sc, cfg = self.context, self.config.query
        t0 = time.perf_counter()
        if part:
            chosen, source, raw = part, "given", part
        else:
            ans = select_part(self._selectors, phrase, task, sc.vocabulary or None, sc.synonyms or None, log_path)
            chosen, source, raw = ans.part, ans.source, ans.raw
        t1 = time.perf_counter()
        res = run_query(sc, phrase, chosen, cfg)
        if not part:  # several selectors: the share that names the same part scales the confidence
            res.info["confidence"]["selector_agreement"] = agreement = selector_agreement(
                self._selectors, phrase, task, chosen, sc.vocabulary or None, sc.synonyms or None)
            res.info["confidence"]["p"] = round(res.info["confidence"]["p"] * agreement, 4)
        t2 = time.perf_counter()
        pose = part_pose(sc.scene.means[res.part_set].astype(np.float64), res.part_relevancy[res.part_set], pose_W_E)
        t3 = time.perf_counter()
        return Answer(object=phrase, task=task, part=chosen, part_source=source, part_raw=raw, mode=res.mode,
                      level=res.level, indices=res.part_set, object_indices=res.object_set,
                      relevancy=res.part_relevancy, T_E_O=pose.T_E_O, T_W_O=pose.T_W_O, extents=pose.extents,
                      confidence=res.confidence,
                      timings={"select_s": t1 - t0, "query_s": t2 - t1, "pose_s": t3 - t2, "total_s": t3 - t0},
                      pose=pose, query=res)

    def answer_tasks(self, tasks: Sequence[tuple[str, str | None]] | None = None, *, object: str | None = None,
                     T_W_E: Any = None, out: str | Path) -> list[ResultRecord]:
        """Answer several tasks and write ``out/results/<task>/`` for each (the query stage and
        `gautoao query`). tasks: (task, forced part or None) pairs; None = the config's
        ``query.tasks``, else the capture's labelled tasks. Returns the result.json records; logs one
        line per task on ``gautoao.query``."""
        todo = list(tasks) if tasks is not None else self.configured_tasks()
        if not todo:
            raise GautoaoError("query: no tasks; list them under query.tasks (or pass --task), or use a capture "
                               "whose labels.json lists tasks")
        results_dir = Path(out) / "results"
        results = []
        for task, forced in todo:
            ans = self._answer(object, task, T_W_E=T_W_E, part=forced, log_path=results_dir / "selection_log.jsonl")
            results.append(self._write(ans, results_dir / slug(task)))
            o = ans.T_E_O[:3, 3] * 100
            _query_log.info(f"task '{task}': part '{ans.part}' ({len(ans.indices)} Gaussians, confidence "
                            f"{ans.confidence:.2f}), origin in E [{o[0]:+.1f}, {o[1]:+.1f}, {o[2]:+.1f}] cm")
        return results

    def configured_tasks(self) -> list[tuple[str, str | None]]:
        """(task, part) from ``query.tasks``, else the capture's labelled tasks (whose labelled parts
        are ground truth, so the selectors still answer them)."""
        if self.config.query.tasks is not None:
            return [(t.task, t.part) for t in self.config.query.tasks]
        return [(str(t["task"]), None) for t in self.context.tasks]

    def save(self, answer: Answer, out_dir: str | Path) -> Path:
        """Write ``answer``'s result folder (result.json, part.ply, heatmap_<k>.png) to ``out_dir``."""
        self._write(answer, Path(out_dir))
        return Path(out_dir)

    def _write(self, answer: Answer, out_dir: Path) -> ResultRecord:
        sc = self.context
        result = ResultRecord(**answer.to_dict(), source=sc.source, versions=sc.versions,
                              **low_confidence_views(self, answer, out_dir))  # when unsure: the views that would help
        return write_result(sc, answer.query, result, out_dir, self.config.query.heatmap_views)


def load_context(ctx: RunContext, scene_dir: Path) -> SceneContext:
    """The SceneContext of a run (scene files, capture views, labels) for its resolved config."""
    from .query.stage import scene_context

    cap = ctx.capture_dir
    cfg = ctx.cfg
    return scene_context(scene_dir, cap if cap.exists() else None, ctx.registry, cfg.preprocess.clip,
                         cfg.reconstruct.splatter, cfg.query)


def run(config: str | Path | RunConfig | Mapping[str, Any], out: str | Path, *, overrides: Sequence[str] = (),
        registry: Any = None, resume: bool = False) -> RunContext:
    """Run a config's stages into the run folder ``out`` (as `gautoao run CONFIG --out OUT`).

    config: a YAML path, a loaded :class:`RunConfig`, or a mapping of sections. Returns the run's
    context (``run_dir``, ``timings``, the resolved ``cfg``). Raises GautoaoError subclasses.
    """
    if isinstance(config, RunConfig):
        if overrides:
            raise ConfigError("run: overrides apply to a YAML path or a mapping, not to a loaded RunConfig")
        cfg = config
    elif isinstance(config, Mapping):
        cfg = load_config(data=dict(config), overrides=overrides)
    else:
        cfg = load_config(config, overrides)
    if registry is None:
        from .registry import load_registry

        registry = load_registry()
    return run_pipeline(cfg, registry, out, resume=resume)
