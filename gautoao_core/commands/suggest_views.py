"""`gautoao suggest-views RUN --task T [--object O] [--count K]`: the arm poses that would most raise
the confidence of an answer (logic in :mod:`gautoao_core.query.next_views`).

Writes a views file (default ``RUN/results/<task>/views.json``) that
``gautoao capture CONFIG --out RUN/capture --resume --views FILE`` adds to the capture.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ._common import add_overrides, registry


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("suggest-views", help="suggest the wrist angles that would most raise an answer's confidence",
                       description=__doc__.split("\n\n", 1)[1] if __doc__ else None)
    p.add_argument("run", type=Path, help="run folder with scene/ and capture/ (from `gautoao run`)")
    p.add_argument("--task", required=True, help="the task whose answer the views are for")
    p.add_argument("--object", help="object phrase (default: the capture's labels.json description)")
    p.add_argument("--part", help="skip the part selectors and use this part")
    p.add_argument("--count", type=int, default=6, help="how many views (default 6)")
    p.add_argument("--step-deg", type=float, default=10.0, help="wrist angle step of the candidates (default 10)")
    p.add_argument("--out", type=Path, help="views file to write (default RUN/results/<task>/views.json)")
    p.add_argument("--json", action="store_true", help="print the views file")
    add_overrides(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    import numpy as np

    from gautoao_core.api import Scene
    from gautoao_core.capture import atomic_write_json
    from gautoao_core.query.answer import slug
    from gautoao_core.query.next_views import suggest_for_scene

    scene = Scene.load(args.run, overrides=args.override, registry=registry())
    doc = suggest_for_scene(scene, args.object, args.task, args.count, step_deg=args.step_deg, part=args.part)
    out = args.out or args.run / "results" / slug(args.task) / "views.json"
    atomic_write_json(out, doc)
    if args.json:
        print(json.dumps(doc, indent=2))
        return 0
    print(f"{args.task!r} -> {doc['part']}: confidence {doc['confidence']:.2f}, predicted "
          f"{doc['predicted_confidence']:.2f} after {len(doc['views'])} views (of {doc['candidates']} candidates)")
    for k, v in enumerate(doc["views"]):
        print(f"  view {k}: wrist {v['wrist_change_deg']:+.0f} deg from frame {v['from_frame']}, joints (deg) "
              + " ".join(f"{a:.1f}" for a in np.degrees(v["joints"])) + f" -> {v['confidence_after']:.2f}")
    print(f"views file: {out}  (add them: gautoao capture CONFIG --out CAPTURE --resume --views {out})")
    return 0
