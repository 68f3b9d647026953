"""`gautoao view RUN [--host 127.0.0.1] [--port N]`: the live 3D viewer of a built scene (viser)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ._common import add_overrides, registry


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("view", help="live 3D viewer of a built scene in the browser (extra: viewer)",
                       description="Serves the scene's Gaussians, capture cameras, the E frame and the answers' "
                                   "part frames; object and task boxes answer live. Stop it with Ctrl+C.")
    p.add_argument("run", type=Path, help="run folder with scene/ from `gautoao run`")
    p.add_argument("--host", default="127.0.0.1",
                   help="interface to bind (default 127.0.0.1, this machine only; 0.0.0.0 serves every network)")
    p.add_argument("--port", type=int, default=8080, help="TCP port (default 8080; the next free one if busy)")
    p.add_argument("--no-answer", action="store_true", help="do not answer the first configured task at start")
    add_overrides(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from gautoao_core.api import Scene
    from gautoao_core.viewer import open_viewer

    scene = Scene.load(args.run, overrides=args.override, registry=registry())
    viewer = open_viewer(scene, host=args.host, port=args.port, answer_first=not args.no_answer)
    print(f"viewer: {viewer.url}   (Ctrl+C stops it)", flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.close()
    return 0
