"""`gautoao kernels [--jobs N] [--json]`: compile every numba kernel into the per-user cache now, in
parallel processes, so that no later run compiles (logic in :mod:`gautoao_core.kernel_build`)."""

from __future__ import annotations

import argparse
import json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("kernels", help="compile the numba kernels into the per-user cache (once per machine)",
                       description="Compile every numba kernel into the per-user cache ($NUMBA_CACHE_DIR, else "
                                   "~/.cache/gautoao/numba) in parallel worker processes. Run once after install or "
                                   "when building a CI image; a run compiles what it uses otherwise.")
    p.add_argument("--jobs", type=int, default=None, metavar="N", help="worker processes (default: one per core)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from gautoao_core.errors import ConfigError
    from gautoao_core.kernel_build import build

    if args.jobs is not None and args.jobs < 1:
        raise ConfigError(f"--jobs must be at least 1 (got {args.jobs})")
    out = build(args.jobs)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    for r in out["groups"]:
        what = f"compiled {r['compiled']} kernel(s) in {r['compile_s']:.1f} s" if r["compiled"] else "already cached"
        print(f"{r['group']:<6} {what}")
    print(f"kernel cache: {out['cache_dir']} ({out['compiled']} compiled, {out['wall_s']:.1f} s, {out['jobs']} jobs)")
    return 0
