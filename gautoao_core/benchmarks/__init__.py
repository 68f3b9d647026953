"""The core's benchmarks: ``gautoao bench NAME``, one module each.

They are contributed the way a plugin contributes its own (:func:`commands` returns the
:class:`~gautoao_core.contributions.CommandSpec` list a ``gautoao_commands`` hook would; the
``bench`` command adds them before the plugins'), and each names its module as a
``"module:function"`` target, so a module is imported only when its benchmark is parsed or run.
Most are ``run(json, quick) -> rows`` functions (:func:`~gautoao_core.contributions.benchmark`);
``confidence.py`` holds the records ``gautoao confidence`` fits the confidence model on.
"""

from __future__ import annotations

from ..contributions import CommandSpec, benchmark, command

_HERE = "gautoao_core.benchmarks"


def commands() -> list[CommandSpec]:
    """``gautoao bench`` sub-commands of the core, each help saying what it measures."""
    return [
        command("bench", "splat", "splatter backends: fwd / fwd+bwd time, peak memory, speed-up over torch-ref",
                f"{_HERE}.splat:add_arguments", f"{_HERE}.splat:main",
                description="Every usable splatter backend at N = 10k and 100k Gaussians, 128x128 and 256x256, "
                            "D = 4 and 16, measured in one run (see gautoao_core.splat.benchmark)."),
        command("bench", "e2e", "the demo end to end: wall and CPU time per stage, what numba compiled (JSON)",
                f"{_HERE}.e2e:add_arguments", f"{_HERE}.e2e:main"),
        benchmark("batch", "batch runner: wall time of six tiny captures in process and on Ray (1 and 2 CPUs), "
                           "Ray's per-task overhead", f"{_HERE}.batch:run"),
        benchmark("dedup", "mask de-duplication: vectorised against the per-pair loop on 200 synthetic masks "
                           "(time, speed-up, same kept masks)", f"{_HERE}.dedup:run"),
        benchmark("fit_steps", "fit steps against held-out PSNR and part-query mIoU per object (one fit per point; "
                               "the steps curve)", f"{_HERE}.fit_steps:run", add_arguments=f"{_HERE}.fit_steps:add_arguments"),
        benchmark("next_views", "part mIoU and confidence after K suggested, random or evenly spaced extra views "
                                "(sim objects, refitted)", f"{_HERE}.next_views:run"),
        benchmark("query", "Scene.answer latency (median, p90, CPU) on a synthetic 100k-Gaussian scene",
                  f"{_HERE}.query:run"),
        benchmark("recon", "reconstruct-stage timings on the demo capture: poses, init, fit, lifting, save",
                  f"{_HERE}.recon:run"),
    ]
