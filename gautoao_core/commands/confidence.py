"""`gautoao confidence collect|fit`: the calibration of the answers' confidence (query/confidence.py).

* ``gautoao confidence collect --out DIR [--objects ...] [--strengths ...] [--quick]``: build the
  simulated benchmark's runs (and their thinned variants: a quarter of the views, one side only)
  under DIR and write the per-task records (features, held-out localisation hits) to
  ``DIR/confidence_records.json``. A folder written by ``gautoao eval`` is reused: its runs are the
  full variant. Logic in :mod:`gautoao_core.benchmarks.confidence`.
* ``gautoao confidence fit DIR... [--test-objects NAME...] [--write]``: print the expected
  calibration error and the reliability tables on objects the model was not fitted on: each object
  scored by the model fitted on the others (leave one object out), or, with ``--test-objects``, those
  objects by the model fitted on the rest. ``--write`` stores the model in the package
  (query/confidence_model.json): fitted on every object, or on the rest with ``--test-objects``.
"""

from __future__ import annotations

import argparse
import copy
import json
from pathlib import Path
from typing import Any

from ._common import add_overrides, registry


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("confidence", help="collect calibration records of the answers' confidence, or fit it",
                       description=__doc__.split("\n\n", 1)[1] if __doc__ else None,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("action", choices=["collect", "fit"])
    p.add_argument("folders", nargs="*", type=Path, help="(fit) folders holding confidence_records.json")
    p.add_argument("--out", type=Path, help="(collect) benchmark folder (an existing `gautoao eval` folder is reused)")
    p.add_argument("--config", type=Path, help="(collect) base config (default: the demo preset)")
    p.add_argument("--objects", nargs="+", metavar="NAME", help="(collect) simulated objects (default: all)")
    p.add_argument("--strengths", nargs="+", choices=["ideal", "default", "doubled"],
                   help="(collect) corruption strengths (default: all three)")
    p.add_argument("--variants", nargs="+", choices=["full", "quarter", "one-side"],
                   help="(collect) capture variants (default: all three)")
    p.add_argument("--every", type=int, default=6, help="(collect) hold out every k-th frame (default 6, as eval)")
    p.add_argument("--quick", action="store_true", help="(collect) eval's --quick capture and fit")
    p.add_argument("--test-objects", nargs="+", metavar="NAME", help="(fit) objects kept out of the fit and scored (default: leave each object out in turn)")
    p.add_argument("--write", action="store_true", help="(fit) store the fitted coefficients in the package")
    p.add_argument("--markdown", type=Path, help="(fit) also write the report as Markdown to this file")
    p.add_argument("--json", action="store_true", help="(fit) print the report as JSON")
    add_overrides(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from gautoao_core.errors import GautoaoError

    if args.action == "collect":
        if args.out is None:
            raise GautoaoError("gautoao confidence collect needs --out DIR")
        return _collect(args)
    if not args.folders:
        raise GautoaoError("gautoao confidence fit needs the folders that hold confidence_records.json")
    return _fit(args)


def _collect(args: argparse.Namespace) -> int:
    from gautoao_core.batch.config import base_data
    from gautoao_core.benchmarks.confidence import RECORDS, VARIANTS, collect_object
    from gautoao_core.capture import atomic_write_json
    from gautoao_core.config import apply_overrides, load_config
    from gautoao_core.errors import GautoaoError
    from gautoao_core.logs import detail
    from gautoao_core.pipeline import run_pipeline
    from gautoao_core.query.eval_runner import QUICK
    from gautoao_core.query.evaluate import STRENGTHS

    reg = registry()
    world = reg.world(None)
    known = list(world.objects())
    objects = args.objects or known
    unknown = sorted(set(objects) - set(known))
    if unknown:
        raise GautoaoError(f"confidence collect: unknown object(s) {unknown}; the '{world.name}' world has {known}")
    overrides = (QUICK if args.quick else []) + list(args.override)
    base = apply_overrides(base_data(args.config), overrides)
    out: Path = args.out.resolve()
    records: list[dict] = []
    for obj in objects:
        cap = out / obj / "capture"
        if not (cap / "transforms.json").exists():
            data = apply_overrides(copy.deepcopy(base), [*world.capture_overrides(obj), "stages=[capture]"])
            with detail():  # the capture's own lines show at -v
                run_pipeline(load_config(data=data), reg, out / obj)
        for sname in args.strengths or list(STRENGTHS):
            data = world.with_strength(base, STRENGTHS[sname])
            data.setdefault("capture", {})["input"] = str(cap)
            records += collect_object(data, reg, out / obj, obj, sname, every=args.every,
                                      variants=args.variants or VARIANTS, world=world.name)
            atomic_write_json(out / RECORDS, {"overrides": overrides, "holdout_every": args.every, "records": records})
    print(f"saved: {out / RECORDS} ({len(records)} records)")
    return 0


def _fit(args: argparse.Namespace) -> int:
    from gautoao_core.benchmarks import confidence as bc
    from gautoao_core.errors import GautoaoError
    from gautoao_core.query.confidence import MODEL_FILE

    records = bc.load_records(args.folders)
    objects = sorted({r["object"] for r in records})
    test = sorted(set(args.test_objects or []))
    validation: dict[str, Any]
    command = "gautoao confidence fit " + " ".join(str(f) for f in args.folders)
    if test:
        if not set(test) < set(objects):
            raise GautoaoError(f"confidence fit: --test-objects must name some, not all, of the recorded objects {objects}")
        fit_on = [o for o in objects if o not in test]
        scored = [r for r in records if r["object"] in test]
        model = bc.fit_model([r for r in records if r["object"] in fit_on])
        p = bc.predictions(model, scored)
        heading = f"Fitted on {', '.join(fit_on)}; scored on {', '.join(test)} (objects not fitted)."
        command += " --test-objects " + " ".join(test)
        validation = {"test_objects": test}
    else:
        if len(objects) < 2:
            raise GautoaoError(f"confidence fit: leave-one-object-out needs records of two objects or more, not {objects}")
        fit_on, scored = objects, records
        p = bc.cross_validated(records)  # each object scored by the model fitted on the others
        model = bc.fit_model(records)
        heading = f"Leave one object out over {', '.join(objects)}: each object scored by the model fitted on the others."
        validation = {"validation": "leave one object out"}
    report = bc.calibration_report(scored, p)
    strengths = sorted({str(r.get("strength")) for r in records})
    model.meta.update({"fit_objects": fit_on, "strengths": strengths, "records": len(records), **validation,
                       "command": command + " --write", "ece": {k: round(v["ece"], 4) for k, v in report.items()}})
    text = bc.report_markdown(report, heading)
    if args.json:
        print(json.dumps({"weights": model.weights, "report": report}, indent=2))
    else:
        print(text, end="")
        print("coefficients: " + json.dumps(model.weights))
    if args.markdown:
        args.markdown.write_text(text)
    if args.write:
        model.save(MODEL_FILE)
        print(f"saved: {MODEL_FILE}")
    return 0
