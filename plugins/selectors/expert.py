"""The expert-table part selector: a YAML table (object, task) -> part, no network needed.

Table format (see ``expert_table.yaml``, the shipped default)::

    version: 1
    objects:
      - object: [bouquet of sunflowers, "*sunflower*"]   # names or fnmatch patterns
        parts:                                           # optional: part -> synonyms
          blossoms: [blossom, flower, flower head]
        tasks:
          - task: [enjoy it, "admire *"]                 # phrasings or fnmatch patterns
            part: blossoms

Matching is case-insensitive on normalised text (punctuation dropped, whitespace collapsed, the
articles a/an/the removed, hyphens as spaces), for the object names and the task phrasings alike.
Order of preference: entries of the user table before those of the default table; within each,
entries whose object name matches exactly before those matched by a pattern; within an entry, an
exact task phrasing before a pattern; otherwise file order. The first hit wins.
"""

from __future__ import annotations

import fnmatch
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from gautoao_core.errors import ConfigError, SelectionError
from gautoao_core.interfaces import PartSelector
from gautoao_core.selection import Vocabulary, normalise_phrase
from gautoao_core.types import PartAnswer

from . import ExpertOptions

_WILDCARDS = set("*?[")


def _as_list(value: Any) -> list[str]:
    if isinstance(value, str):
        return [value]
    return [str(v) for v in value]


class _TaskRow(BaseModel):
    model_config = ConfigDict(extra="forbid")
    task: list[str] = Field(min_length=1)
    part: str = Field(min_length=1)

    @field_validator("task", mode="before")
    @classmethod
    def _split(cls, v: Any) -> Any:
        return _as_list(v) if isinstance(v, (str, list, tuple)) else v


class _ObjectRow(BaseModel):
    model_config = ConfigDict(extra="forbid")
    object: list[str] = Field(min_length=1)
    parts: dict[str, list[str]] = {}
    tasks: list[_TaskRow] = Field(min_length=1)

    @field_validator("object", mode="before")
    @classmethod
    def _split(cls, v: Any) -> Any:
        return _as_list(v) if isinstance(v, (str, list, tuple)) else v

    @field_validator("parts", mode="before")
    @classmethod
    def _syn_lists(cls, v: Any) -> Any:
        if isinstance(v, dict):
            return {str(k): _as_list(s) if s is not None else [] for k, s in v.items()}
        return v

    @model_validator(mode="after")
    def _parts_known(self) -> _ObjectRow:
        if self.parts:
            vocab = Vocabulary.build(list(self.parts), self.parts)
            for row in self.tasks:
                if vocab.match(row.part)[0] is None:
                    raise ValueError(f"task {row.task[0]!r} answers part {row.part!r}, which is not listed under "
                                     f"parts ({', '.join(self.parts)})")
        return self


class _Table(BaseModel):
    model_config = ConfigDict(extra="forbid")
    version: int = 1
    objects: list[_ObjectRow]


@dataclass(frozen=True)
class _Pattern:
    text: str  # normalised
    wild: bool

    @classmethod
    def make(cls, raw: str) -> _Pattern:
        text = normalise_phrase(raw, keep_wildcards=True)
        return cls(text, bool(_WILDCARDS & set(text)))

    def exact(self, s: str) -> bool:
        return not self.wild and self.text == s

    def pattern(self, s: str) -> bool:
        return self.wild and fnmatch.fnmatchcase(s, self.text)


@dataclass(frozen=True)
class _Entry:
    names: tuple[_Pattern, ...]
    tasks: tuple[tuple[tuple[_Pattern, ...], str], ...]
    vocabulary: Vocabulary | None
    source: str


def load_table(path: str | Path | None = None) -> list[_Entry]:
    """Parse and validate one table (``None`` = the shipped default); ConfigError names the problem."""
    if path is None:
        text = resources.files(__package__).joinpath("expert_table.yaml").read_text(encoding="utf-8")
        where = "expert_table.yaml (default)"
    else:
        p = Path(path).expanduser()
        if not p.is_file():
            raise ConfigError(f"expert part selector: table file {p} does not exist; fix the 'table' option")
        text, where = p.read_text(encoding="utf-8"), str(p)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"expert part selector: {where} is not valid YAML: {exc}") from None
    try:
        table = _Table.model_validate(data)
    except ValidationError as exc:
        lines = [f"{'.'.join(str(x) for x in e['loc'])}: {e['msg']}" for e in exc.errors()]
        raise ConfigError(f"expert part selector: {where} is not a valid table:\n  " + "\n  ".join(lines)) from None
    entries = []
    for row in table.objects:
        vocab = Vocabulary.build(list(row.parts), row.parts) if row.parts else None
        entries.append(_Entry(
            names=tuple(_Pattern.make(n) for n in row.object),
            tasks=tuple((tuple(_Pattern.make(t) for t in tr.task), tr.part) for tr in row.tasks),
            vocabulary=vocab, source=where))
    return entries


class ExpertSelector(PartSelector):
    """Looks the (object, task) pair up in the tables; raises SelectionError when nothing matches."""

    deterministic = True
    accepts_feedback = False

    def __init__(self, entries: Sequence[_Entry], label: str = "expert") -> None:
        self.entries = list(entries)
        self.label = label
        self.last_exchange: dict[str, Any] | None = None

    def lookup(self, object_phrase: str, task: str) -> tuple[_Entry, str] | None:
        """The matching entry and the part it names, or None."""
        obj, tsk = normalise_phrase(object_phrase), normalise_phrase(task)
        candidates: list[_Entry] = []
        for source in dict.fromkeys(e.source for e in self.entries):  # user table first, then default
            table = [e for e in self.entries if e.source == source]
            exact = [e for e in table if any(p.exact(obj) for p in e.names)]
            candidates += exact + [e for e in table if e not in exact and any(p.pattern(obj) for p in e.names)]
        for entry in candidates:
            for kind in ("exact", "pattern"):
                for patterns, part in entry.tasks:
                    if any(getattr(p, kind)(tsk) for p in patterns):
                        return entry, part
        return None

    def select(self, object_phrase: str, task: str, vocabulary: Sequence[str] | None = None) -> PartAnswer:
        hit = self.lookup(object_phrase, task)
        if hit is None:
            self.last_exchange = {"prompt": f"table lookup: object={object_phrase!r} task={task!r}", "match": None}
            raise SelectionError(
                f"expert part selector: no table entry for object {object_phrase!r} and task {task!r}; "
                "add one to your own table (option 'table') or use another selector")
        entry, part = hit
        answer = part
        if vocabulary:
            # Speak the caller's vocabulary: try the table's part and its synonyms against it.
            target = Vocabulary.build(list(vocabulary))
            names = [part]
            if entry.vocabulary is not None:
                canon = entry.vocabulary.match(part)[0] or part
                names = [canon] + [t for t, c in entry.vocabulary.terms if c == canon]
            for name in names:
                found = target.match(name)[0]
                if found is not None:
                    answer = found
                    break
        self.last_exchange = {"prompt": f"table lookup: object={object_phrase!r} task={task!r}",
                              "match": {"table": entry.source, "part": part}}
        return PartAnswer(part=answer, raw=part, source=self.label)


def make_expert(options: ExpertOptions) -> ExpertSelector:
    entries: list[_Entry] = []
    if options.table:
        entries += load_table(options.table)
    if options.use_default_table:
        entries += load_table(None)
    if not entries:
        raise ConfigError("expert part selector: no table to use; set 'table' or keep use_default_table: true")
    return ExpertSelector(entries)
