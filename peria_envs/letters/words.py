"""Word lists of the Spell tasks and the letter-multiset arithmetic their checkers and oracles share.

The lists ship as plain text under ``peria_envs/data/words/`` (one lower-case word a line, ``#``
comments), so that what counts as a correct answer is fixed, inspectable and versioned.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from functools import cache
from pathlib import Path

WORD_LISTS = ("cs_conferences", "transportation", "english")
DATA_DIR = Path(__file__).resolve().parent.parent / "data" / "words"


@cache
def load(name: str) -> tuple[str, ...]:
    """The words of a shipped list, lower case, in file order, without duplicates."""
    if name not in WORD_LISTS:
        raise ValueError(f"unknown word list {name!r}; choose from {', '.join(WORD_LISTS)}")
    seen: dict[str, None] = {}
    for line in (DATA_DIR / f"{name}.txt").read_text(encoding="utf-8").splitlines():
        word = line.split("#", 1)[0].strip().lower()
        if word:
            if not word.isalpha() or not word.isascii():
                raise ValueError(f"{name}.txt: {word!r} is not a plain a-z word")
            seen[word] = None
    return tuple(seen)


@cache
def word_set(name: str) -> frozenset[str]:
    return frozenset(load(name))


def counts(letters: Iterable[str]) -> Counter:
    """Case-insensitive multiset of letters."""
    return Counter(c.lower() for c in letters)


def spellable(word: str, available: Counter) -> bool:
    """Whether ``word`` can be laid out with the letters of ``available`` (each used once)."""
    need = Counter(word.lower())
    return all(available.get(c, 0) >= n for c, n in need.items())


def spellable_words(letters: Iterable[str], name: str, min_len: int = 1) -> list[str]:
    """Words of list ``name`` spellable from ``letters``, longest first, then alphabetical."""
    have = counts(letters)
    total = sum(have.values())
    out = [w for w in load(name) if min_len <= len(w) <= total and spellable(w, have)]
    return sorted(out, key=lambda w: (-len(w), w))


def longest_spellable(letters: Iterable[str], name: str = "english") -> int:
    """Length of the longest word of list ``name`` spellable from ``letters`` (0 when none)."""
    found = spellable_words(letters, name)
    return len(found[0]) if found else 0


__all__ = ["WORD_LISTS", "counts", "load", "longest_spellable", "spellable", "spellable_words", "word_set"]
