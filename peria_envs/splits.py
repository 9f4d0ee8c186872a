"""Generalization levels and the seed ranges that keep training and evaluation apart.

``level="train"`` is the training distribution.  ``L1`` (unseen placements) uses the same objects
and phrasings with reset seeds drawn from a disjoint range: an env at level L1 maps the reset seed
``s`` to ``L1_SEED_OFFSET + s``, and training seeds must stay below that offset.  ``L2`` swaps
the palette for the held-out colors.  (Letters/VIMA and L3 phrasings are defined with their domains.)
"""

from __future__ import annotations

LEVELS = ("train", "L1", "L2")
TRAIN_SEED_LIMIT = 1_000_000
L1_SEED_OFFSET = 1_000_000
L2_SEED_OFFSET = 2_000_000


def check_level(level: str) -> str:
    if level not in LEVELS:
        raise ValueError(f"unknown level {level!r}; choose one of {', '.join(LEVELS)}")
    return level


def layout_seed(level: str, seed: int) -> int:
    """The seed that drives layout sampling for a reset seed at this level."""
    check_level(level)
    if seed < 0:
        raise ValueError(f"reset seeds must be non-negative, got {seed}")
    if level == "train":
        if seed >= TRAIN_SEED_LIMIT:
            raise ValueError(f"training seeds must be < {TRAIN_SEED_LIMIT}; use level='L1' for held-out placements")
        return seed
    if seed >= TRAIN_SEED_LIMIT:
        raise ValueError(f"seeds must be < {TRAIN_SEED_LIMIT} (they are offset per level)")
    return (L1_SEED_OFFSET if level == "L1" else L2_SEED_OFFSET) + seed
