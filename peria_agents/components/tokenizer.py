"""A word-level tokenizer built from the dataset's own instructions.

The Blocks&Bowls instructions come from templates with a vocabulary of a few hundred words, so a
closed word vocabulary (plus ``<unk>`` for held-out words, e.g. L2 colours) is exact and needs no
download, unlike BPE tokenizers whose merges come from a hub.
"""

from __future__ import annotations

import json
import os
import re
from collections import Counter
from collections.abc import Iterable, Sequence
from pathlib import Path

import torch

PAD, UNK, BOS, EOS = "<pad>", "<unk>", "<bos>", "<eos>"
SPECIALS = (PAD, UNK, BOS, EOS)
_WORD = re.compile(r"[a-z0-9]+|[^\sa-z0-9]")


def words(text: str) -> list[str]:
    """Lower-cased words and punctuation marks (the unit of the vocabulary)."""
    return _WORD.findall(text.lower())


class WordTokenizer:
    """Maps text to fixed-length id tensors; ``<pad>`` is id 0 so padding masks are ``ids == 0``."""

    def __init__(self, vocab: Sequence[str], max_len: int = 32):
        if tuple(vocab[: len(SPECIALS)]) != SPECIALS:
            raise ValueError(f"the vocabulary must start with {SPECIALS}")
        self.vocab = list(vocab)
        self.index = {w: i for i, w in enumerate(self.vocab)}
        self.max_len = int(max_len)

    @classmethod
    def build(cls, texts: Iterable[str], max_len: int = 32, min_count: int = 1) -> WordTokenizer:
        """A vocabulary of every word seen at least ``min_count`` times, sorted (deterministic)."""
        counts = Counter(w for t in texts for w in words(t))
        vocab = list(SPECIALS) + sorted(w for w, c in counts.items() if c >= min_count and w not in SPECIALS)
        return cls(vocab, max_len)

    def __len__(self) -> int:
        return len(self.vocab)

    def encode(self, text: str) -> list[int]:
        """Ids of ``<bos> words <eos>``, truncated to ``max_len`` (no padding)."""
        ids = [self.index[BOS]] + [self.index.get(w, self.index[UNK]) for w in words(text)] + [self.index[EOS]]
        return ids[: self.max_len]

    def __call__(self, texts: str | Sequence[str]) -> torch.Tensor:
        """``[max_len]`` (one text) or ``[B, max_len]`` int64 ids, zero-padded."""
        single = isinstance(texts, str)
        batch = [texts] if single else list(texts)
        out = torch.zeros(len(batch), self.max_len, dtype=torch.long)
        for i, t in enumerate(batch):
            ids = self.encode(t)
            out[i, : len(ids)] = torch.tensor(ids, dtype=torch.long)
        return out[0] if single else out

    def decode(self, ids: Sequence[int]) -> str:
        return " ".join(self.vocab[i] for i in ids if self.vocab[i] not in SPECIALS)

    def unknown_words(self, text: str) -> list[str]:
        return [w for w in words(text) if w not in self.index]

    def to_json(self) -> dict:
        return {"type": "word", "max_len": self.max_len, "vocab": self.vocab}

    @classmethod
    def from_json(cls, d: dict) -> WordTokenizer:
        if d.get("type") != "word":
            raise ValueError(f"not a word tokenizer: {d.get('type')!r}")
        return cls(d["vocab"], d["max_len"])

    def save(self, path: str | os.PathLike) -> None:
        Path(path).write_text(json.dumps(self.to_json(), indent=0))

    @classmethod
    def load(cls, path: str | os.PathLike) -> WordTokenizer:
        return cls.from_json(json.loads(Path(path).read_text()))
