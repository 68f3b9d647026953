"""Part selection: answer validation, vocabulary mapping and the fallback chain of selectors.

A part selector (an LLM, an expert table, a fixed answer) turns ``(object, task)`` into a part
phrase. Free text from a language model is not trusted: :func:`validate_answer` accepts only a
short noun phrase (at most :data:`MAX_WORDS` words of letters, not a sentence) and, when the
object's part names are known, maps it onto one of them (plural and synonym aware) or rejects it.
:func:`select_part` asks the selectors in order, re-asks a non-deterministic one after an invalid
answer (telling it why), falls back to the next selector, and writes every exchange to a JSON-lines
log in the run folder.

Optional selector protocol, used when present (third-party selectors need none of it):

* ``deterministic: bool``: True means asking again gives the same answer, so it is asked once.
* ``accepts_feedback: bool``: ``select(..., feedback=str)`` is accepted; the feedback says why the
  previous answer was refused.
* ``last_exchange: dict | None``: what the last ``select`` call sent and received (``prompt``,
  ``transport`` attempts, ...), already free of secrets; merged into the log record.
* ``redact(text) -> str``: removes secrets the selector knows of (API keys) from any text.
"""

from __future__ import annotations

import json
import re
import time
import unicodedata
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Union

from .errors import SelectionError
from .interfaces import PartSelector
from .types import PartAnswer

#: A part name has at most this many words ("flower head", "spray nozzle tip").
MAX_WORDS = 4
#: Leading words dropped from answers and table phrases before matching.
ARTICLES = frozenset({"a", "an", "the"})
_LEADING_DETERMINERS = ARTICLES | {"its", "their", "this", "that"}
#: Words that betray a sentence or an explanation rather than a part name.
_SENTENCE_WORDS = frozenset({
    "is", "are", "was", "were", "be", "been", "am", "i", "you", "we", "it", "should", "would", "could",
    "can", "will", "must", "answer", "think", "because", "sorry", "cannot", "can't", "don't", "please",
    "here", "which", "use", "grab", "hold", "need", "needs",
})
_CONJUNCTIONS = frozenset({"and", "or", "nor", "plus"})
_QUOTES = "\"'`\u2018\u2019\u201c\u201d\u00ab\u00bb"
_THINK = re.compile(r"<think>.*?</think>", re.DOTALL | re.IGNORECASE)
_LABEL = re.compile(r"^\s*(final answer|answer|part)\s*[:=-]\s*", re.IGNORECASE)
_WORD = re.compile(r"^[^\W\d_]+(?:['-][^\W\d_]+)*$")


# ----------------------------------------------------------------------------------- phrases


def normalise_phrase(text: str, *, keep_wildcards: bool = False) -> str:
    """Lower-case, drop quotes, punctuation and the articles a/an/the, collapse whitespace.

    Hyphens and underscores become spaces ("flower-head" == "flower head"). With
    ``keep_wildcards`` the fnmatch characters ``* ? [ ]`` survive, so table patterns and the text
    they are matched against are normalised the same way.
    """
    s = unicodedata.normalize("NFKC", str(text)).lower()
    keep = "*?[]" if keep_wildcards else ""
    s = re.sub(r"[-_/]", " ", s)
    s = "".join(ch if (ch.isalnum() or ch.isspace() or ch in keep or ch == "'") else " " for ch in s)
    s = s.replace("'", "")  # "bottle's" -> "bottles": possessives never matter for matching
    words = [w for w in s.split() if w not in ARTICLES]
    return " ".join(words)


def word_forms(word: str) -> set[str]:
    """The word and its plausible singular forms: leaves -> leaf, bodies -> body, knives -> knife."""
    forms = {word}
    if len(word) > 3 and word.endswith("ies"):
        forms.add(word[:-3] + "y")
    if len(word) > 3 and word.endswith("ves"):
        forms.update({word[:-3] + "f", word[:-3] + "fe"})
    if len(word) > 2 and word.endswith("es"):
        forms.add(word[:-2])
    if len(word) > 1 and word.endswith("s") and not word.endswith("ss"):
        forms.add(word[:-1])
    return forms


def phrases_match(a: str, b: str) -> bool:
    """Two normalised phrases name the same thing: equal but for the number of the last word."""
    wa, wb = a.split(), b.split()
    if len(wa) != len(wb) or not wa:
        return False
    if wa[:-1] != wb[:-1]:
        return False
    return bool(word_forms(wa[-1]) & word_forms(wb[-1]))


# -------------------------------------------------------------------------------- vocabulary


@dataclass(frozen=True)
class Vocabulary:
    """The known parts of one object: canonical names and, per name, its synonyms.

    Built from a capture's ``labels.json`` (``parts`` and ``synonyms``) or an expert table.
    """

    canonical: tuple[str, ...]
    #: (normalised term, canonical name) pairs, canonical names included as their own terms.
    terms: tuple[tuple[str, str], ...] = field(repr=False)

    @classmethod
    def build(cls, parts: Sequence[str], synonyms: Mapping[str, Sequence[str]] | None = None) -> Vocabulary:
        """``parts``: canonical names; ``synonyms``: canonical name -> other names of it.

        Synonym keys that are not in ``parts`` are matched to a part the plural-aware way
        (``{"blossom": [...]}`` extends part "blossoms"); unknown keys are ignored.
        """
        canon = tuple(dict.fromkeys(str(p) for p in parts if str(p).strip()))
        terms: list[tuple[str, str]] = [(normalise_phrase(p), p) for p in canon]
        for key, names in (synonyms or {}).items():
            nk = normalise_phrase(key)
            owner = next((p for p in canon if phrases_match(normalise_phrase(p), nk)), None)
            if owner is None:
                continue
            if isinstance(names, str):
                names = [names]
            terms.extend((normalise_phrase(n), owner) for n in names if normalise_phrase(n))
        return cls(canon, tuple(dict.fromkeys(t for t in terms if t[0])))

    def __bool__(self) -> bool:
        return bool(self.canonical)

    def match(self, phrase: str) -> tuple[str | None, str]:
        """Map a normalised phrase to its canonical part: ``(name, "")`` or ``(None, reason)``.

        Tried in order, the first rule that names exactly one part wins: the phrase is a known term
        (number-insensitive); the phrase ends with a known term ("sunflower stems" -> stems);
        a known term ends with the phrase ("head" -> "hammer head").
        """
        p = normalise_phrase(phrase)
        rules = (
            lambda term: phrases_match(p, term),
            lambda term: _ends_with(p, term),
            lambda term: _ends_with(term, p),
        )
        for rule in rules:
            hits = sorted({canon for term, canon in self.terms if rule(term)}, key=self.canonical.index)
            if len(hits) == 1:
                return hits[0], ""
            if len(hits) > 1:
                return None, f"'{phrase}' is ambiguous between the parts {', '.join(hits)}"
        return None, f"'{phrase}' is not a known part; known parts: {', '.join(self.canonical)}"


def _ends_with(longer: str, shorter: str) -> bool:
    wl, ws = longer.split(), shorter.split()
    if not ws or len(ws) >= len(wl):
        return False
    return phrases_match(" ".join(wl[-len(ws):]), shorter)


# -------------------------------------------------------------------------------- validation


@dataclass(frozen=True)
class Verdict:
    """Result of checking one answer: ``ok``; ``part`` (canonical when a vocabulary exists); ``reason``."""

    ok: bool
    part: str = ""
    reason: str = ""


def strip_reasoning(text: str) -> str:
    """Remove ``<think>...</think>`` blocks some local reasoning models emit before the answer."""
    return _THINK.sub("", text)


def validate_answer(text: str | None, vocabulary: Vocabulary | None = None) -> Verdict:
    """Accept a short noun phrase naming one part; map it onto ``vocabulary`` when given.

    Cleaning: ``<think>`` blocks, markdown emphasis, surrounding quotes, a leading ``Answer:``
    label, trailing punctuation and leading articles/possessives ("the", "its") are removed.
    Refused: empty text; several lines; inner sentence punctuation; more than one part ("blade and
    handle", "stem, leaf"); words with digits or symbols; more than :data:`MAX_WORDS` words; words
    that only occur in sentences ("is", "you", "should", ...); with a vocabulary, a phrase that maps
    to no known part or to more than one.
    """
    if text is None:
        return Verdict(False, reason="no answer text")
    t = strip_reasoning(str(text)).strip()
    lines = [ln for ln in t.splitlines() if ln.strip()]
    if not lines:
        return Verdict(False, reason="empty answer")
    if len(lines) > 1:
        return Verdict(False, reason=f"answer has {len(lines)} lines; expected a single part name")
    # Markdown emphasis and symbols (emoji, bullets) carry no meaning in a part name.
    t = "".join(ch for ch in lines[0] if unicodedata.category(ch) not in {"So", "Sk", "Cf"})
    t = re.sub(r"[*_#]+", "", t).lstrip("-• ")
    t = _LABEL.sub("", t).strip().strip(_QUOTES).strip()
    t = t.rstrip(".!;:, ").strip().strip(_QUOTES).strip()
    if not t:
        return Verdict(False, reason="empty answer")
    if re.search(r"[,/&+]", t):
        return Verdict(False, reason=f"'{t}' names more than one part; expected exactly one")
    if re.search(r"[.!?;:()\[\]{}]", t):
        return Verdict(False, reason=f"'{t}' looks like a sentence, not a part name")
    words = unicodedata.normalize("NFKC", t).lower().split()
    while words and words[0] in _LEADING_DETERMINERS:
        words.pop(0)
    if not words:
        return Verdict(False, reason="empty answer after removing articles")
    if any(w in _SENTENCE_WORDS for w in words):
        return Verdict(False, reason=f"'{' '.join(words)}' looks like a sentence, not a part name")
    if any(w in _CONJUNCTIONS for w in words):
        return Verdict(False, reason=f"'{' '.join(words)}' names more than one part; expected exactly one")
    if len(words) > MAX_WORDS:
        return Verdict(False, reason=f"answer has {len(words)} words; a part name has at most {MAX_WORDS}")
    bad = [w for w in words if not _WORD.match(w)]
    if bad:
        return Verdict(False, reason=f"'{bad[0]}' is not a word (letters only in a part name)")
    phrase = " ".join(words)
    if vocabulary:
        canon, reason = vocabulary.match(phrase)
        if canon is None:
            return Verdict(False, reason=reason)
        return Verdict(True, part=canon)
    return Verdict(True, part=normalise_phrase(phrase) or phrase)


# ----------------------------------------------------------------------------- the chain


SelectorItem = Union[PartSelector, "tuple[str, PartSelector]"]


def selector_label(item: Any) -> tuple[str, Any]:
    """``(label, selector)`` of a chain item: a selector or a ``(label, selector)`` pair."""
    if isinstance(item, tuple) and len(item) == 2:
        return str(item[0]), item[1]
    return str(getattr(item, "label", "") or type(item).__name__), item


class ExchangeLog:
    """Append-only JSON-lines log of selector exchanges (``None`` path: keeps records in memory only)."""

    def __init__(self, path: str | Path | None) -> None:
        self.path = Path(path) if path is not None else None
        self.records: list[dict[str, Any]] = []
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)

    def write(self, record: dict[str, Any], redactors: Sequence[Any] = ()) -> None:
        record = {"time": time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime()) + "Z", **record}
        line = json.dumps(record, ensure_ascii=False, default=str)
        for redact in redactors:  # last line of defence: a selector's secrets never reach the disk
            line = redact(line)
        self.records.append(json.loads(line))
        if self.path is not None:
            with open(self.path, "a", encoding="utf-8") as f:
                f.write(line + "\n")


def select_part(
    selectors: Sequence[SelectorItem],
    object: str,
    task: str,
    vocabulary: Sequence[str] | Vocabulary | None = None,
    synonyms: Mapping[str, Sequence[str]] | None = None,
    log_path: str | Path | None = None,
    *,
    attempts: int = 2,
) -> PartAnswer:
    """Ask ``selectors`` in order until one gives a valid part; return it as a :class:`PartAnswer`.

    selectors: selectors or ``(label, selector)`` pairs, tried in order (a fallback chain).
    vocabulary / synonyms: the object's known part names and their synonyms; when given, the
    answer is mapped to a canonical name (``PartAnswer.part``) or refused.
    log_path: JSON-lines file (appended) with one record per exchange: selector, attempt, prompt,
    raw answer, verdict, reason, part, seconds, transport attempts; and a final ``result`` record.
    attempts: how often a non-deterministic selector is asked before falling back (>= 1).

    ``PartAnswer.raw`` is the selector's raw text and ``source`` its label. Raises SelectionError
    listing every failure when no selector gives a valid answer.
    """
    if attempts < 1:
        raise SelectionError(f"attempts must be >= 1, got {attempts}")
    items = [selector_label(s) for s in selectors]
    if not items:
        raise SelectionError("no part selectors are configured; add one under query.part_selectors, e.g. {plugin: expert}")
    vocab = vocabulary if isinstance(vocabulary, Vocabulary) else (
        Vocabulary.build(vocabulary, synonyms) if vocabulary else None)
    vocab_list = list(vocab.canonical) if vocab else None
    log = ExchangeLog(log_path)
    redactors = [r for _, s in items if callable(r := getattr(s, "redact", None))]
    failures: list[str] = []
    for label, sel in items:
        tries = 1 if getattr(sel, "deterministic", False) else attempts
        feedback: str | None = None
        for attempt in range(1, tries + 1):
            record: dict[str, Any] = {"event": "exchange", "selector": label, "attempt": attempt,
                                      "object": object, "task": task, "vocabulary": vocab_list}
            t0 = time.perf_counter()
            try:
                kwargs = {"feedback": feedback} if feedback and getattr(sel, "accepts_feedback", False) else {}
                answer = sel.select(object, task, vocab_list, **kwargs)
            except Exception as exc:  # any failure of one selector moves on to the next one
                record.update(_exchange_details(sel), verdict="error", seconds=round(time.perf_counter() - t0, 4),
                              reason=f"{type(exc).__name__}: {exc}")
                log.write(record, redactors)
                failures.append(f"{label} (attempt {attempt}): {record['reason']}")
                break  # transport retries happen inside the selector; asking again won't help
            seconds = round(time.perf_counter() - t0, 4)
            raw = answer.raw or answer.part
            verdict = validate_answer(answer.part if answer.part else answer.raw, vocab)
            record.update(_exchange_details(sel), raw=raw, verdict="accepted" if verdict.ok else "rejected",
                          part=verdict.part or None, reason=verdict.reason or None, seconds=seconds)
            log.write(record, redactors)
            if verdict.ok:
                source = answer.source or label
                log.write({"event": "result", "object": object, "task": task, "part": verdict.part,
                           "source": source, "selector": label}, redactors)
                return PartAnswer(part=verdict.part, raw=raw, source=source)
            failures.append(f"{label} (attempt {attempt}): answered {raw!r}: {verdict.reason}")
            feedback = (f"Your previous answer {raw.strip()!r} could not be used: {verdict.reason}. "
                        "Reply with the name of one part only.")
    log.write({"event": "failed", "object": object, "task": task, "failures": failures}, redactors)
    where = f"; every exchange is logged in {log.path}" if log.path is not None else ""
    msg = "\n  - ".join([f"no part selector gave a usable part for object {object!r}, task {task!r}", *failures])
    for redact in redactors:
        msg = redact(msg)
    raise SelectionError(f"{msg}\nfix: check the selectors' settings, or add an expert-table entry "
                         f"or a 'fixed' selector at the end of the chain{where}")


def _exchange_details(selector: Any) -> dict[str, Any]:
    details = getattr(selector, "last_exchange", None)
    return dict(details) if isinstance(details, Mapping) else {}
