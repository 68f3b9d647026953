"""Every option's description says what it does in at most two lines, without measurement histories
(the measurements behind a default are in docs/results.md)."""

from __future__ import annotations

import re

from gautoao_core.config import reference_markdown
from gautoao_core.registry import load_registry

#: About two lines of text.
MAX_CHARS = 200
#: Words of a measurement report, not of an option's meaning.
HISTORY = re.compile(r"\bgave\b|\bmeasured\b|\bdB\b|mIoU|no gain|docs/results\.md,|\bon \d+ cores\b")


def _descriptions() -> list[tuple[str, str, str]]:
    out, section = [], ""
    for line in reference_markdown(load_registry()).splitlines():
        if line.startswith("### "):
            section = line[4:]
        elif line.startswith("| `"):
            cells = line.strip("|").split(" | ")
            out.append((section, cells[0].strip(" `"), cells[-1].strip()))
    return out


def test_descriptions_are_short_and_say_what_the_option_does():
    rows = _descriptions()
    assert len(rows) > 200  # the run sections and every built-in plugin
    too_long = [f"{s} {o} ({len(d)} chars)" for s, o, d in rows if len(d) > MAX_CHARS]
    histories = [f"{s} {o}: {d}" for s, o, d in rows if HISTORY.search(d)]
    missing = [f"{s} {o}" for s, o, d in rows if not d]
    assert too_long == [] and histories == [] and missing == []
