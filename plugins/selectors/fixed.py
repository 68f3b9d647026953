"""The fixed part selector: always answers the part written in the config (no model, no table)."""

from __future__ import annotations

from collections.abc import Sequence

from gautoao_core.errors import ConfigError
from gautoao_core.interfaces import PartSelector
from gautoao_core.types import PartAnswer

from . import FixedOptions


class FixedSelector(PartSelector):
    deterministic = True
    accepts_feedback = False

    def __init__(self, part: str, label: str = "fixed") -> None:
        self.part = part
        self.label = label
        self.last_exchange = {"prompt": f"fixed part {part!r}"}

    def select(self, object_phrase: str, task: str, vocabulary: Sequence[str] | None = None) -> PartAnswer:
        return PartAnswer(part=self.part, raw=self.part, source=self.label)


def make_fixed(options: FixedOptions) -> FixedSelector:
    if not options.part.strip():
        raise ConfigError("fixed part selector: option 'part' is empty; write the part to answer, "
                          "e.g. {plugin: fixed, part: stem}")
    return FixedSelector(options.part.strip())
