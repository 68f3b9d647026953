"""`gautoao bench e2e`: the demo's pipeline (sim world) timed stage by stage.

Runs capture, preprocess, reconstruct and query of the demo preset, one stage after the other in
one run folder, and reports per stage the wall time and the process CPU time (user + sys of all
threads, less sensitive than wall time to other work on the machine), the reconstruct stage's own
parts (poses, init, fit, lifting, save; from the scene's meta.json), the load average before and
after, the thread counts (torch, numba) and what numba compiled during the run: a run that
compiled nothing found every kernel in the cache (``kernels.cache == "warm"``). The compile time is
part of the stage that first used each kernel; ``kernels.compile_s`` says how much.

``--frames`` and ``--size`` change the capture (the scaling table in docs/results.md is made from
them); ``-o key=value`` overrides any other option of the preset.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

from ..kernel_cache import CompileRecorder

STAGE_ORDER = ("capture", "preprocess", "reconstruct", "query")


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``gautoao bench e2e`` (and its description, for ``--help``)."""
    p.description = __doc__.split("\n\n")[1] if __doc__ else None
    p.add_argument("--frames", type=int, default=None, metavar="N",
                   help="frames to capture (a multiple of the preset's tilt count, 2; default: the preset's 48)")
    p.add_argument("--size", default=None, metavar="WxH", help="capture resolution (default: the preset's 320x240)")
    p.add_argument("--object", default=None, metavar="NAME", help="simulated object (default: sunflowers)")
    p.add_argument("--json", dest="json_file", type=Path, default=None, metavar="FILE",
                   help="also write the JSON to FILE (it is always printed on stdout)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="keep the run folder here (default: a temporary folder, removed afterwards)")
    p.add_argument("-o", "--override", action="append", default=[], metavar="KEY=VALUE",
                   help="override a preset option (repeatable), e.g. -o reconstruct.iterations=600")


def main(args: argparse.Namespace) -> int:
    over = list(args.override)
    over += frame_overrides(args.frames) + size_overrides(args.size)
    if args.object:
        over[:0] = [f"capture.camera.object={args.object}", "query.tasks=null"]
    if args.out is not None:  # the stages log to stderr; stdout carries the JSON only
        result = run(over, args.out)
    else:
        with tempfile.TemporaryDirectory(prefix="gautoao-bench-e2e-") as tmp:
            result = run(over, Path(tmp) / "run")
    text = json.dumps(result, indent=2)
    print(text)
    if args.json_file is not None:
        args.json_file.write_text(text + "\n")
    return 0


def frame_overrides(frames: int | None) -> list[str]:
    """Overrides for ``frames`` frames: the demo turns the wrist through ``steps`` angles at each of
    its two tilts."""
    if frames is None:
        return []
    from gautoao_core.errors import ConfigError

    if frames < 2 or frames % 2:
        raise ConfigError(f"--frames {frames}: give an even number >= 2 (the demo captures each wrist angle at 2 tilts)")
    return [f"capture.trajectory.steps={frames // 2}"]


def size_overrides(size: str | None) -> list[str]:
    """Overrides for a ``WxH`` capture resolution."""
    if size is None:
        return []
    from gautoao_core.errors import ConfigError

    w, sep, h = size.lower().partition("x")
    if not (sep and w.isdigit() and h.isdigit() and int(w) >= 16 and int(h) >= 16):
        raise ConfigError(f"--size {size!r}: give WIDTHxHEIGHT in pixels, each >= 16, e.g. 320x240")
    return [f"capture.camera.width={int(w)}", f"capture.camera.height={int(h)}"]


def run(overrides: list[str], run_dir: Path) -> dict[str, Any]:
    """Run the demo preset's stages one by one into ``run_dir`` and return the timing record."""
    from gautoao_core.config import load_config, preset_path
    from gautoao_core.pipeline import run_pipeline
    from gautoao_core.registry import load_registry

    load_start = os.getloadavg()
    wall0, cpu0 = time.perf_counter(), time.process_time()
    with CompileRecorder() as compiled:
        registry = load_registry()
        cfg = load_config(preset_path(), overrides)
        stages: dict[str, dict[str, Any]] = {}
        for name in (s for s in STAGE_ORDER if s in cfg.stages):
            w, c = time.perf_counter(), time.process_time()
            n_compiled, t_compiled = len(compiled.records), compiled.seconds
            run_pipeline(cfg.model_copy(update={"stages": [name]}), registry, run_dir)
            stages[name] = {"wall_s": round(time.perf_counter() - w, 3), "cpu_s": round(time.process_time() - c, 3),
                            "kernels_compiled": len(compiled.records) - n_compiled,
                            "compile_s": round(compiled.seconds - t_compiled, 3)}
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    scene = _scene_meta(run_dir)
    if "reconstruct" in stages and scene:
        stages["reconstruct"]["parts_s"] = {k: round(v, 3) for k, v in scene.get("timings_s", {}).items()}
    cam = cfg.capture.camera
    return {
        "benchmark": "e2e",
        "object": getattr(cam, "object", None),
        "frames_captured": _count_frames(run_dir),
        "frames_used": len(scene.get("frames_used", [])) if scene else None,
        "size": [getattr(cam, "width", None), getattr(cam, "height", None)],
        "iterations": cfg.reconstruct.iterations,
        "gaussians": scene.get("n_gaussians") if scene else None,
        "wall_s": round(wall, 3), "cpu_s": round(cpu, 3),
        "stages": stages,
        "kernels": compiled.summary(),
        "load_average": {"start": [round(x, 2) for x in load_start], "end": [round(x, 2) for x in os.getloadavg()]},
        "threads": _threads(cfg),
        "overrides": overrides,
    }


def _scene_meta(run_dir: Path) -> dict[str, Any]:
    path = run_dir / "scene" / "meta.json"
    return json.loads(path.read_text()) if path.is_file() else {}


def _count_frames(run_dir: Path) -> int | None:
    path = run_dir / "capture" / "transforms.json"
    return len(json.loads(path.read_text()).get("frames", [])) if path.is_file() else None


def _threads(cfg: Any) -> dict[str, Any]:
    import numba
    import torch

    return {"cpus": os.cpu_count(), "torch": torch.get_num_threads(),
            "torch_fit_and_lift": cfg.reconstruct.fit.torch_threads or torch.get_num_threads(),
            "numba": numba.get_num_threads(), "numba_threading_layer": _threading_layer(),
            "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY")}


def _threading_layer() -> str | None:
    import numba

    try:
        return str(numba.threading_layer())
    except ValueError:  # no parallel kernel ran in this process
        return None


