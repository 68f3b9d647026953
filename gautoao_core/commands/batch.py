"""`gautoao batch CAPTURE... | --manifest FILE --out DIR`: the pipeline over many captures, one task
each, on a local Ray cluster (default), an existing one (``--ray ADDRESS``) or in this process
(``--ray none``). Writes DIR/<name>/ per capture and DIR/summary.json, DIR/summary.md
(docs/batch.md). Exit code 1 when any capture failed."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ._common import add_overrides, default_run_dir

#: CLI flag -> BatchConfig field (each flag overrides the manifest's `batch:` section).
_FLAGS = {"num_cpus": float, "num_gpus": float, "memory_mb": int, "max_retries": int, "retries": int, "every": int}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("batch", help="run the pipeline over many captures (Ray), resumable, with a summary",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("captures", nargs="*", type=Path, metavar="CAPTURE", help="capture folders (one task each)")
    p.add_argument("--manifest", type=Path, help="captures, one per line, or YAML with per-capture overrides and tasks")
    p.add_argument("--out", type=Path, help="batch folder (default: a new runs/batch-NNN)")
    p.add_argument("--config", type=Path, help="base config (default: the manifest's, else the demo preset)")
    p.add_argument("--resume", action="store_true", help="skip captures whose run folder is complete; run the rest")
    p.add_argument("--ray", metavar="ADDRESS", help="join this Ray cluster ('auto', HOST:PORT, ray://HOST:PORT); "
                   "'none' runs in this process; 'local' (default) starts a cluster on this machine")
    p.add_argument("--num-cpus", dest="num_cpus", type=float, help="CPUs per task (default 1)")
    p.add_argument("--num-gpus", dest="num_gpus", type=float, help="GPUs per task (default 0)")
    p.add_argument("--memory-mb", dest="memory_mb", type=int, help="memory per task in MB (default: no request)")
    p.add_argument("--max-retries", dest="max_retries", type=int, help="Ray re-runs after a worker dies (default 2)")
    p.add_argument("--retries", type=int, help="re-runs after a transient error inside a task (default 1)")
    p.add_argument("--every", type=int, help="labelled captures: hold out every k-th frame for evaluation (default 6; 0: none)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_overrides(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from gautoao_core import batch as b
    from gautoao_core.config import _format
    from gautoao_core.errors import ConfigError, GautoaoError
    from gautoao_core.logs import get_logger

    if args.resume and args.out is None:
        raise GautoaoError("batch --resume needs --out DIR, the batch folder to continue")
    manifest = b.load_manifest(args.manifest) if args.manifest else b.Manifest()
    manifest.captures += [b.CaptureEntry(path=p.resolve()) for p in args.captures]
    if args.config is not None:
        manifest.config = args.config.resolve()
    flags = {("holdout_every" if k == "every" else k): getattr(args, k) for k in _FLAGS if getattr(args, k) is not None}
    try:
        manifest.batch = b.BatchConfig.model_validate({**manifest.batch.model_dump(), **flags})
    except ValidationError as exc:
        raise ConfigError("batch: " + "; ".join(_format(exc))) from None
    out = (args.out or default_run_dir("batch")).resolve()
    jobs = b.plan_jobs(manifest, out, args.override)
    backend = b.make_backend(args.ray, manifest.batch)
    try:
        get_logger("gautoao.batch").info(f"{len(jobs)} captures -> {out} ({backend.name})")
        summary = b.run_batch(jobs, out, backend, resume=args.resume)
    finally:
        backend.close()
    if args.json:
        print(json.dumps(summary.model_dump(mode="json"), indent=2))
    else:
        c = summary.counts
        print(f"{c['ok']} ok, {c['failed']} failed: {out / 'summary.md'}")
    return 1 if summary.counts["failed"] else 0
