"""DIR/summary.json and DIR/summary.md: one line per capture, rewritten atomically as tasks finish."""

from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel, Field

from ..capture import atomic_write_bytes
from .task import CaptureRecord

#: Version of the summary.json layout.
SUMMARY_SCHEMA_VERSION = 1


class BatchSummary(BaseModel):
    schema_version: int = SUMMARY_SCHEMA_VERSION
    backend: str = Field(description="Where the tasks ran: in-process or ray (address).")
    counts: dict[str, int] = Field(default_factory=dict, description="status -> number of captures.")
    captures: list[CaptureRecord] = Field(default_factory=list, description="In manifest order.")


def summarise(records: list[CaptureRecord], backend: str) -> BatchSummary:
    counts = {s: sum(r.status == s for r in records) for s in ("ok", "failed", "pending")}
    return BatchSummary(backend=backend, counts=counts, captures=records)


def _fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f}"


def summary_markdown(s: BatchSummary) -> str:
    lines = ["# GauTOAO batch", "",
             f"{s.counts.get('ok', 0)} ok, {s.counts.get('failed', 0)} failed, {s.counts.get('pending', 0)} pending "
             f"({s.backend}). Answers: task -> part (confidence), part origin in E in cm; evaluation: "
             "mIoU / localisation accuracy in percent (docs/evaluation.md).", "",
             "| capture | status | answers | gautoao mIoU / acc. | langsplat mIoU / acc. | stage times (s) | error |",
             "|---|---|---|---|---|---|---|"]
    for r in s.captures:
        ans = "<br>".join(f"{a.task} -> {a.part} ({a.confidence:.2f}) at "
                          f"[{', '.join(f'{row[3] * 100:+.1f}' for row in a.T_E_O[:3])}]" for a in r.answers)
        ev = [(f"{_fmt(e.get('miou'))} / {_fmt(e.get('accuracy'))}" if e else "-")
              for e in ((r.evaluation or {}).get(m) for m in ("gautoao", "langsplat"))]
        times = ", ".join(f"{k} {v:.1f}" for k, v in r.timings_s.items())
        err = (r.error or "").replace("|", "\\|")
        lines.append(f"| {r.name} | {r.status} | {ans or '-'} | {ev[0]} | {ev[1]} | {times or '-'} | {err} |")
    return "\n".join(lines) + "\n"


def write_summary(out: Path, s: BatchSummary) -> None:
    atomic_write_bytes(out / "summary.json", s.model_dump_json(indent=2).encode(), durable=False)
    atomic_write_bytes(out / "summary.md", summary_markdown(s).encode(), durable=False)
