"""Generalization levels and the seed ranges that keep training and evaluation apart.

The levels are defined in the versioned data file ``peria_envs/data/splits.yaml`` (see
``docs/levels.md``):

- ``train``: the training distribution; reset seeds ``0 .. TRAIN_SEED_LIMIT - 1`` are the layout seeds.
- ``L1`` unseen placements: training objects and phrasings, layout seed ``L1_SEED_OFFSET + s``.
- ``L2`` novel objects: held-out colors (Blocks&Bowls, Letters), held-out letter cases (Letters:
  upper-case J Q X Z, lower-case f k w y), shapes and textures (VIMA).
- ``L3`` novel combinations: held-out (template, attribute) pairings and paraphrased instructions.

Every level has its own layout-seed range, so no two levels can share a layout.  This module
reads the file once (cached) and answers what an env needs: :func:`attributes`,
:func:`instruction_template`, :func:`heldout_pairs`; :func:`heldout_uses` says which held-out
things an episode uses (``tests/test_splits.py`` proves training episodes use none).
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

LEVELS = ("train", "L1", "L2", "L3")
TRAIN_SEED_LIMIT = 1_000_000
L1_SEED_OFFSET = 1_000_000
L2_SEED_OFFSET = 2_000_000
L3_SEED_OFFSET = 3_000_000
SEED_OFFSETS: dict[str, int] = {"train": 0, "L1": L1_SEED_OFFSET, "L2": L2_SEED_OFFSET, "L3": L3_SEED_OFFSET}


def episode_seed(run_seed: int, env_id: str, index: int) -> int:
    """The reset seed of episode ``index`` of ``env_id`` in a run (or collection) seeded ``run_seed``.

    It depends only on these three, so results do not depend on worker count or order; the env maps
    it into its level's layout-seed range.
    """
    import zlib

    return zlib.crc32(f"{run_seed}/{env_id}/{index}".encode()) % TRAIN_SEED_LIMIT
DOMAINS = ("blocks_bowls", "letters", "vima")
#: The levels whose episodes follow the training phrasings and pairings.
TRAINING_LIKE = ("train", "L1", "L2")

DATA_FILE = Path(__file__).resolve().parent / "data" / "splits.yaml"
_PLACEHOLDER = re.compile(r"{(\w*)}")


def check_level(level: str) -> str:
    """``level`` if it is one of :data:`LEVELS`, else ``ValueError``."""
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
    return SEED_OFFSETS[level] + seed


def seed_range(level: str) -> range:
    """The layout seeds of a level (disjoint from every other level's)."""
    off = SEED_OFFSETS[check_level(level)]
    return range(off, off + TRAIN_SEED_LIMIT)


def level_of_layout_seed(seed: int) -> str:
    """The level a layout seed belongs to (inverse of :func:`layout_seed`)."""
    for level in LEVELS:
        if seed in seed_range(level):
            return level
    raise ValueError(f"layout seed {seed} lies in no level's range")


def episode_split_key(level: str, seed: int) -> tuple[str, int]:
    """Identity of an episode's layout across levels: (level of its layout seed, layout seed).

    Two episodes can only share a layout when their keys are equal, and a key names one level.
    """
    s = layout_seed(level, seed)
    return level_of_layout_seed(s), s


# ---------------------------------------------------------------------------------- the data file
@cache
def load_splits() -> dict[str, Any]:
    """The parsed ``splits.yaml`` (cached; do not mutate), validated against this module."""
    import yaml

    data = yaml.safe_load(DATA_FILE.read_text(encoding="utf-8"))
    _validate(data)
    return data


def version() -> int:
    """Version of the split definitions (bumped whenever a level's episodes change)."""
    return int(load_splits()["version"])


def _validate(data: dict[str, Any]) -> None:
    if not isinstance(data.get("version"), int):
        raise ValueError("splits.yaml: top-level integer 'version' missing")
    seeds = data["seeds"]
    if seeds["limit"] != TRAIN_SEED_LIMIT or dict(seeds["offsets"]) != SEED_OFFSETS:
        raise ValueError("splits.yaml: seed ranges disagree with peria_envs.splits")
    for domain in DOMAINS:
        levels = data["domains"][domain]["attributes"]
        if set(levels) != set(LEVELS):
            raise ValueError(f"splits.yaml: {domain} must define attributes for {LEVELS}")
    for task, spec in data["tasks"].items():
        if spec.get("domain") not in DOMAINS or not spec.get("train") or not spec.get("L3"):
            raise ValueError(f"splits.yaml: task {task} needs a domain, train and L3 phrasings")
        want = placeholders(spec["train"][0])
        for text in [*spec["train"], *spec["L3"]]:
            if placeholders(text) != want:
                raise ValueError(f"splits.yaml: {task}: {text!r} does not use the placeholders {sorted(want)}")


def placeholders(template: str) -> frozenset[str]:
    """The ``{slot}`` names of a template."""
    return frozenset(_PLACEHOLDER.findall(template))


def attributes(domain: str, level: str) -> dict[str, tuple[str, ...]]:
    """Attribute sets of a domain at a level, e.g. ``attributes("vima", "L2")["dragged_shapes"]``.

    Keys: blocks_bowls ``colors``; letters ``letters``, ``cases``, ``colors``; vima
    ``dragged_shapes``, ``base_shapes``, ``dragged_textures``, ``base_textures``.  Lists keep the
    file's order (envs sample from them with ``rng.choice``).
    """
    check_level(level)
    spec = _domain(domain)["attributes"][level]
    return {k: tuple(str(v) for v in vals) for k, vals in spec.items()}


def heldout_attributes(domain: str) -> dict[str, tuple[str, ...]]:
    """The L2-only attribute values of a domain (never used by a train, L1 or L3 episode)."""
    return {k: tuple(str(v) for v in vals) for k, vals in (_domain(domain).get("heldout") or {}).items()}


def _domain(domain: str) -> dict[str, Any]:
    domains = load_splits()["domains"]
    if domain not in domains:
        raise ValueError(f"unknown domain {domain!r}; choose one of {', '.join(domains)}")
    return domains[domain]


def tasks(domain: str | None = None) -> tuple[str, ...]:
    """Bare task names with phrasings in the file (optionally of one domain)."""
    return tuple(t for t, s in load_splits()["tasks"].items() if domain is None or s["domain"] == domain)


def _task(task: str) -> dict[str, Any] | None:
    return load_splits()["tasks"].get(bare_task_name(task))


def bare_task_name(task: str) -> str:
    """``"PERIA/StackAllBlocks-v0"`` -> ``"StackAllBlocks"`` (bare names pass through)."""
    name = task.split("/", 1)[-1]
    return re.sub(r"-v\d+$", "", name)


def phrasings(task: str, level: str) -> tuple[str, ...]:
    """The phrasings a task may use at a level: the training ones, or the held-out L3 ones."""
    spec = _task(task)
    if spec is None:
        return ()
    return tuple(spec["L3"] if check_level(level) == "L3" else spec["train"])


def instruction_template(
    task: str, level: str, rng: np.random.Generator | None = None, default: str | None = None
) -> str:
    """The instruction template of one episode.

    At train/L1/L2 it is the first training phrasing (the env's ``TEMPLATE``: training
    instructions stay what they always were; ``rng`` is not used, so layouts stay as they were).
    At L3 it is a held-out paraphrase, drawn with ``rng`` (the first one without ``rng``).  A task
    missing from the file gets ``default`` (``KeyError`` if that is None too).
    """
    options = phrasings(task, level)
    if not options:
        if default is None:
            raise KeyError(f"task {task!r} has no phrasings in {DATA_FILE.name} and no default was given")
        return default
    if level == "L3" and rng is not None and len(options) > 1:
        return str(options[int(rng.integers(len(options)))])
    return str(options[0])


def heldout_pairs(task: str, level: str = "L3") -> dict[str, tuple[str, ...]]:
    """Held-out (template, attribute) pairings: slot -> values that fill it only at L3.

    At L3 a task with pairings always fills the slot with one of these values; at every other
    level it never does.  Empty for other levels (and tasks without pairings).
    """
    spec = _task(task)
    if check_level(level) != "L3" or spec is None:
        return {}
    return {k: tuple(str(v) for v in vals) for k, vals in (spec.get("L3_pairs") or {}).items()}


def heldout_uses(
    task: str,
    domain: str,
    attrs: Mapping[str, Iterable[str]] | None = None,
    slots: Mapping[str, Any] | None = None,
    instruction: str | None = None,
) -> dict[str, list[str]]:
    """Which held-out things an episode uses: ``{"L2": [...], "L3": [...]}`` (empty lists if none).

    ``attrs`` maps attribute names (as in :func:`attributes`) to the values the scene uses,
    ``slots`` are the instruction slots and ``instruction`` the final instruction text.  A
    training (or L1) episode must use nothing; an L2 episode must use an L2 thing and an L3
    episode an L3 thing (``tests/test_splits.py``).
    """
    out: dict[str, list[str]] = {"L2": [], "L3": []}
    held = heldout_attributes(domain)
    for key, values in (attrs or {}).items():
        values = list(values)
        bad = sorted(set(map(str, values)) & set(held.get(key, ())))
        out["L2"] += [f"{key}={v}" for v in bad]
        # L3 recombines training values: a value the training distribution never gives this role
        novel = set(attributes(domain, "L3").get(key, ())) - set(attributes(domain, "train").get(key, ()))
        out["L3"] += [f"{key}={v}" for v in sorted(set(map(str, values)) & novel)]
    for slot, values in heldout_pairs(task, "L3").items():
        if slots is not None and str(slots.get(slot)) in values:
            out["L3"].append(f"{bare_task_name(task)}.{slot}={slots[slot]}")
    if instruction is not None:
        for template in phrasings(task, "L3"):
            if _matches(template, instruction):
                out["L3"].append(f"phrasing {template!r}")
    return out


def _matches(template: str, text: str) -> bool:
    """Whether ``text`` is ``template`` with its slots filled in."""
    parts = _PLACEHOLDER.split(template)
    pattern = "".join(re.escape(p) if i % 2 == 0 else ".+?" for i, p in enumerate(parts))
    return re.fullmatch(pattern, text) is not None


__all__ = [
    "DATA_FILE",
    "DOMAINS",
    "L1_SEED_OFFSET",
    "L2_SEED_OFFSET",
    "L3_SEED_OFFSET",
    "LEVELS",
    "SEED_OFFSETS",
    "TRAIN_SEED_LIMIT",
    "attributes",
    "bare_task_name",
    "check_level",
    "episode_split_key",
    "heldout_attributes",
    "heldout_pairs",
    "heldout_uses",
    "instruction_template",
    "layout_seed",
    "level_of_layout_seed",
    "load_splits",
    "phrasings",
    "placeholders",
    "seed_range",
    "tasks",
    "version",
]
