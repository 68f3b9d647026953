"""CLIP's byte-level BPE tokenizer, written from its published description.

Text is cleaned (HTML unescaped, ``ftfy`` if installed, whitespace collapsed, lower-cased), split
with CLIP's pattern (contractions, letter runs, single digits, other symbol runs), each piece's
UTF-8 bytes are mapped to printable characters, the last one marked with ``</w>``, and merged
with the ranked merge list of the vocabulary file (``bpe_simple_vocab_16e6.txt.gz`` for the
released models: a header line, then one ``"a b"`` merge per line). Token ids: 256 byte symbols,
the same 256 with ``</w>``, one per merge, then ``<|startoftext|>`` and ``<|endoftext|>``
(49408 ids for the released vocabulary). :meth:`ClipTokenizer.__call__` returns int64
(B, context_length) = [sot, tokens..., eot, 0...], truncated so that eot is always present.
"""

from __future__ import annotations

import functools
import gzip
import html
from pathlib import Path

import numpy as np

from gautoao_core.errors import PluginError

SOT = "<|startoftext|>"
EOT = "<|endoftext|>"
#: Merges used from the released vocabulary file (49152 - 256 - 2 = 48894).
CLIP_NUM_MERGES = 48894


@functools.lru_cache(maxsize=1)
def bytes_to_unicode() -> dict[int, str]:
    """Reversible map of the 256 byte values to printable unicode characters (no whitespace/control)."""
    keep = list(range(ord("!"), ord("~") + 1)) + list(range(ord("¡"), ord("¬") + 1)) + list(range(ord("®"), ord("ÿ") + 1))
    table = {b: chr(b) for b in keep}
    extra = 0
    for b in range(256):
        if b not in table:
            table[b] = chr(256 + extra)
            extra += 1
    return table


def clean_text(text: str) -> str:
    try:
        import ftfy  # optional, as in CLIP: repairs mojibake

        text = ftfy.fix_text(text)
    except ImportError:
        pass
    text = html.unescape(html.unescape(text))
    return " ".join(text.split()).strip().lower()


class ClipTokenizer:
    """BPE tokenizer over a merges file (plain or gzip). ``max_merges`` limits the merges read."""

    def __init__(self, merges_path: str | Path, max_merges: int = CLIP_NUM_MERGES, context_length: int = 77) -> None:
        try:
            import regex
        except ImportError as exc:  # CLIP's split pattern needs unicode classes (\p{L})
            from gautoao_core.errors import MissingDependencyError

            raise MissingDependencyError("regex", "onnx", "the CLIP tokenizer") from exc
        path = Path(merges_path)
        if not path.is_file():
            raise PluginError(f"CLIP BPE vocabulary file not found at '{path}'")
        opener = gzip.open if path.suffix == ".gz" else open
        with opener(path, "rt", encoding="utf-8") as f:
            lines = f.read().split("\n")
        merges = [tuple(line.split()) for line in lines[1:1 + max_merges] if line.strip()]
        if any(len(m) != 2 for m in merges):
            raise PluginError(f"'{path}' is not a BPE merges file (expected a header line, then 'a b' per line)")
        byte_syms = list(bytes_to_unicode().values())
        vocab = byte_syms + [s + "</w>" for s in byte_syms] + ["".join(m) for m in merges] + [SOT, EOT]
        self.encoder = {tok: i for i, tok in enumerate(vocab)}
        self.decoder = dict(enumerate(vocab))
        self.ranks = {m: i for i, m in enumerate(merges)}
        self._by_rank = dict(enumerate(merges))
        self.byte_encoder = bytes_to_unicode()
        self.byte_decoder = {v: k for k, v in self.byte_encoder.items()}
        self.sot_id, self.eot_id = self.encoder[SOT], self.encoder[EOT]
        self.context_length = context_length
        self.path = path
        self._cache: dict[str, list[str]] = {SOT: [SOT], EOT: [EOT]}
        self._pattern = regex.compile(
            r"""<\|startoftext\|>|<\|endoftext\|>|'s|'t|'re|'ve|'m|'ll|'d|[\p{L}]+|[\p{N}]|[^\s\p{L}\p{N}]+""",
            regex.IGNORECASE)

    @property
    def vocab_size(self) -> int:
        return len(self.encoder)

    def _bpe(self, piece: str) -> list[str]:
        if piece in self._cache:
            return self._cache[piece]
        word = list(piece[:-1]) + [piece[-1] + "</w>"]
        while len(word) > 1:
            pairs = [(self.ranks.get((a, b), None), k) for k, (a, b) in enumerate(zip(word, word[1:], strict=False))]
            ranked = [p for p in pairs if p[0] is not None]
            if not ranked:
                break
            best = min(ranked)[0]
            first, second = self._by_rank[best]
            merged: list[str] = []
            k = 0
            while k < len(word):  # merge every occurrence of the best pair, left to right
                if k < len(word) - 1 and word[k] == first and word[k + 1] == second:
                    merged.append(first + second)
                    k += 2
                else:
                    merged.append(word[k])
                    k += 1
            word = merged
        self._cache[piece] = word
        return word

    def encode(self, text: str) -> list[int]:
        """Token ids of ``text`` without sot/eot."""
        ids: list[int] = []
        for piece in self._pattern.findall(clean_text(text)):
            chars = "".join(self.byte_encoder[b] for b in piece.encode("utf-8"))
            ids.extend(self.encoder[t] for t in self._bpe(chars))
        return ids

    def decode(self, ids: list[int] | np.ndarray) -> str:
        """Text of token ids (sot, eot and padding 0 after eot are dropped)."""
        toks = []
        for i in [int(i) for i in ids]:
            if i == self.eot_id:
                break
            if i != self.sot_id:
                toks.append(self.decoder[i])
        raw = bytearray(self.byte_decoder[c] for c in "".join(toks))
        return raw.decode("utf-8", errors="replace").replace("</w>", " ").strip()

    def __call__(self, texts: str | list[str], context_length: int | None = None) -> np.ndarray:
        """int64 (B, context_length): [sot, ids..., eot, 0, ...]; long texts are cut, eot kept last."""
        ctx = context_length or self.context_length
        if isinstance(texts, str):
            texts = [texts]
        out = np.zeros((len(texts), ctx), np.int64)
        for row, text in enumerate(texts):
            ids = [self.sot_id] + self.encode(text)[: ctx - 2] + [self.eot_id]
            out[row, : len(ids)] = ids
        return out
