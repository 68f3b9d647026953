"""Problems found while validating a folder: raised at once by a strict reader, or all collected.

One validator serves both callers: ``read_capture`` stops at the first problem (a stage needs a
good capture), ``gautoao check`` lists every problem. The validator reports each problem with
:meth:`Findings.add` and goes on to the next check; in strict mode ``add`` raises instead.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .errors import CaptureError, GautoaoError


@dataclass(frozen=True)
class Problem:
    """What is wrong (naming the file and frame) and how to fix it."""

    what: str
    fix: str = ""

    @property
    def message(self) -> str:
        return f"{self.what}; {self.fix}" if self.fix else self.what


@dataclass
class Findings:
    """Collects problems (``collect=True``) or raises ``error`` on the first one."""

    collect: bool = False
    error: type[GautoaoError] = CaptureError
    problems: list[Problem] = field(default_factory=list)

    def add(self, what: str, fix: str = "") -> None:
        problem = Problem(what, fix)
        if not self.collect:
            raise self.error(problem.message)
        self.problems.append(problem)

    def extend(self, problems: list[Problem], prefix: str = "") -> None:
        for p in problems:
            self.add(prefix + p.what, p.fix)
