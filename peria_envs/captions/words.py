"""Small text helpers of the captions: lists, plurals, articles, counts."""

from __future__ import annotations

from collections import Counter


def join(items: list[str]) -> str:
    """'a', 'a and b', 'a, b and c' (empty string for no items)."""
    items = [str(i) for i in items]
    if len(items) <= 1:
        return "".join(items)
    return ", ".join(items[:-1]) + " and " + items[-1]


def plural(noun: str, n: int = 2) -> str:
    """Plural of a noun phrase's head word ('block' -> 'blocks', 'letter N' -> 'letters N')."""
    if n == 1:
        return noun
    head, sep, rest = noun.partition(" ")
    if head.endswith(("s", "x", "z", "ch", "sh")):
        head += "es"
    elif head.endswith("y") and head[-2:-1] not in tuple("aeiou"):
        head = head[:-1] + "ies"
    else:
        head += "s"
    return head + sep + rest


def article(phrase: str) -> str:
    """'a red block' / 'an orange block' (indefinite article for a noun phrase)."""
    return ("an " if phrase[:1].lower() in "aeiou" else "a ") + phrase


def count_phrase(n: int, noun: str) -> str:
    """'1 block', '3 blocks'."""
    return f"{n} {plural(noun, n)}"


def all_of(n: int) -> str:
    """'both' for two, 'all 5' for more (as in 'both blocks are small')."""
    return "both" if n == 2 else f"all {n}"


def capitalize(text: str) -> str:
    return text[:1].upper() + text[1:]


def color_list(colors: list[str]) -> str:
    """'gray, red and yellow' when each color occurs once, else '2 gray, 1 red and 3 yellow'."""
    counts = Counter(colors)
    order = list(dict.fromkeys(colors))
    if all(counts[c] == 1 for c in order):
        return join(order)
    return join([f"{counts[c]} {c}" for c in order])
