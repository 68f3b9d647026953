"""A deterministic text embedding for any string (the simulated CLIP text tower; not a learned model).

How a phrase becomes a unit vector in R^dim:

1. lower-case, split into alphanumeric words, drop stop words ("a", "the", "of", "it", ...);
2. each word is reduced to a crude singular ("blossoms" -> "blossom", "leaves" -> "leaf",
   "knives" -> "knife", "brushes" -> "brush"), so plurals land on the same point;
3. each word contributes ``w_word * h(word) + w_char * mean(h(trigram))`` where ``h`` maps a
   string to a fixed pseudo-random Gaussian vector (seeded by its CRC32; in 512 dimensions two
   different strings are nearly orthogonal) and the trigrams are those of ``<word>``, so spelling
   variants share part of their vector;
4. synonyms: a lexicon of synonym groups (by default every object's part name with its synonyms,
   and its name with its description, from the sim object library; more with ``extra_synonyms``)
   gives each group a concept vector ``h("concept:" + group)``; a word or whole phrase in a group
   adds ``w_concept`` times the mean of its groups' vectors. Synonyms therefore share most of
   their direction ("stems" . "stalks" ~ 0.5) while unrelated words stay near 0. The lexicon
   stands in for the associations a real CLIP learned from web data; names it does not know
   still match themselves exactly, which is what a labels.json brings.
5. the word vectors are summed and the result is L2-normalised.
"""

from __future__ import annotations

import re
import zlib
from collections.abc import Iterable, Sequence
from functools import lru_cache

import numpy as np

STOP_WORDS = frozenset("a an the of it its to into onto on in with and or for this that some please by at from "
                       "my your their his her one".split())


def words(text: str) -> list[str]:
    return [w for w in re.findall(r"[a-z0-9]+", text.lower()) if w not in STOP_WORDS]


def singular(word: str) -> str:
    """A crude English singular: enough for part names (not a lemmatiser)."""
    w = word
    if len(w) > 4 and w.endswith("ives"):
        return w[:-3] + "fe"
    if len(w) > 4 and w.endswith("ves"):
        return w[:-3] + "f"
    if len(w) > 4 and w.endswith("ies"):
        return w[:-3] + "y"
    if len(w) > 4 and w.endswith(("ches", "shes", "sses", "xes", "zes")):
        return w[:-2]
    if len(w) > 3 and w.endswith("s") and not w.endswith(("ss", "us", "is")):
        return w[:-1]
    return w


def normalise(text: str) -> str:
    """The phrase key: singular content words joined by spaces."""
    return " ".join(singular(w) for w in words(text))


@lru_cache(maxsize=65536)
def _hash_vec(key: str, dim: int) -> np.ndarray:
    rng = np.random.default_rng(zlib.crc32(key.encode()))
    v = rng.standard_normal(dim)
    return v / np.linalg.norm(v)


def default_synonym_groups() -> list[list[str]]:
    """Synonym groups from the sim object library: [part, *synonyms] and [name, description]."""
    from .objects import BUILDERS, build_object

    groups: list[list[str]] = []
    for name in BUILDERS:
        obj = build_object(name)
        groups.append([obj.name.replace("_", " "), obj.description])
        for part in obj.parts:
            groups.append([part, *obj.synonyms.get(part, [])])
    return groups


class TextEmbedder:
    """Deterministic phrase embeddings (see the module docstring). Thread-safe, cached."""

    def __init__(self, dim: int = 512, groups: Iterable[Sequence[str]] = (), w_word: float = 1.0,
                 w_char: float = 0.35, w_concept: float = 1.1) -> None:
        self.dim = dim
        self.w_word, self.w_char, self.w_concept = w_word, w_char, w_concept
        self._groups: dict[str, list[str]] = {}
        for g in groups:
            members = [normalise(m) for m in g if normalise(m)]
            if not members:
                continue
            gid = "|".join(sorted(set(members)))
            for m in members:
                self._groups.setdefault(m, [])
                if gid not in self._groups[m]:
                    self._groups[m].append(gid)
        self._cache: dict[str, np.ndarray] = {}

    def _concept(self, key: str) -> np.ndarray | None:
        gids = self._groups.get(key)
        if not gids:
            return None
        return np.mean([_hash_vec("concept:" + g, self.dim) for g in gids], axis=0)

    def _word(self, w: str) -> np.ndarray:
        v = self.w_word * _hash_vec("word:" + w, self.dim)
        padded = f"<{w}>"
        grams = [padded[i:i + 3] for i in range(len(padded) - 2)]
        if grams:
            v = v + self.w_char * np.mean([_hash_vec("tri:" + g, self.dim) for g in grams], axis=0)
        c = self._concept(w)
        if c is not None:
            v = v + self.w_concept * c
        return v

    def embed(self, text: str) -> np.ndarray:
        """float32 (dim,) unit vector for ``text`` (any string; the empty phrase gets a fixed vector)."""
        key = normalise(text)
        if key in self._cache:
            return self._cache[key]
        toks = key.split()
        if not toks:
            v = _hash_vec("empty:", self.dim).copy()
        else:
            v = np.sum([self._word(t) for t in toks], axis=0)
            c = self._concept(key) if len(toks) > 1 else None
            if c is not None:  # a multi-word synonym ("flower heads") joins its group as a whole
                v = v + self.w_concept * len(toks) * c
        v = (v / np.linalg.norm(v)).astype(np.float32)
        self._cache[key] = v
        return v

    def embed_many(self, texts: Sequence[str]) -> np.ndarray:
        if len(texts) == 0:
            return np.zeros((0, self.dim), np.float32)
        return np.stack([self.embed(t) for t in texts])
