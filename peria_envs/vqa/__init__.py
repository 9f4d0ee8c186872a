"""Privileged VQA pairs from ``info["annotations"]``, after Table 6 of the PERIA paper (App. F.1).

Five perception capabilities (object recognition, color recognition, size identification, number
counting, spatial relationship), four question templates each, worded exactly as in Table 6, with
Yes/No and open-ended answers computed from the annotation - never guessed.  A question that does
not apply to the scene still gets its true answer ("Does the letter appear on the table?" in a
blocks scene: "No, ..."; blocks in bowls with no bowls: "There are no bowls ...").

Questions about what the robot did (manipulating, relocated, moved in total) need the earlier
keyframes of the episode: pass them as ``history``; without it those questions are left out.

Scenes with VIMA-BENCH objects (``captions.is_vima``) get shape and texture questions too
(:data:`VIMA_TEMPLATES`: the shape in an area, the texture of a shape, counts by shape, texture and
base); other scenes get exactly the Table 6 questions.

Every item is ``{"category", "question", "answer", "answer_type", "value"}``: ``answer`` is a
sentence starting with "Yes"/"No" for Yes/No questions, ``value`` its machine-readable form
(bool, int or list of strings) for exact-match metrics.

The templates: ``table6.py`` (Table 6) and ``vima.py`` (shapes and textures).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from peria_envs import captions as cap
from peria_envs.vqa.table6 import CATEGORIES, TEMPLATES, Template, _blocks
from peria_envs.vqa.vima import VIMA_TEMPLATES, VimaTemplate, generate_vima

Ann = dict[str, Any]
QA = dict[str, Any]

#: Color in the Table 6 wording of the manipulation question; ``rng`` may substitute another.
DEFAULT_COLOR = "red"


def _pick_color(ann: Ann, frames: list[Ann], rng: np.random.Generator | None) -> str:
    """The color of the manipulation question: Table 6's 'red', or with ``rng`` a block color of
    the scene (half the time the color of the block just carried, so Yes and No both occur)."""
    colors = sorted({str(b["color"]) for b in _blocks(ann) if b.get("color")})
    if rng is None or not colors:
        return DEFAULT_COLOR
    if len(frames) >= 2 and rng.random() < 0.5:
        p = cap.action_change(frames[-2], ann).primary
        obj = cap.by_id(frames[-2]).get(p) if p else None
        if obj is not None and obj.get("kind") == "block" and obj.get("color"):
            return str(obj["color"])
    return str(colors[int(rng.integers(len(colors)))])


def generate(ann: Ann, history: list[Ann] | None = None, rng: np.random.Generator | None = None) -> list[QA]:
    """Every Table 6 question answered for ``ann``, in the table's order.

    ``history``: earlier annotations of the same episode, oldest first (``[]`` at the first frame);
    enables the three questions about what the robot did.  ``rng`` only varies the phrasing (the
    color asked about); without it the wording is Table 6's verbatim.
    """
    frames = None if history is None else [*history, ann]
    color = _pick_color(ann, frames or [ann], rng)
    out = []
    for t in TEMPLATES:
        if t.needs_history and frames is None:
            continue
        answer, value = t.answer(ann, frames or [ann], color)
        out.append(
            {
                "category": t.category,
                "question": t.question.format(color=color),
                "answer": answer,
                "answer_type": t.answer_type,
                "value": value,
            }
        )
    return out + generate_vima(ann, rng)


def sample(
    ann: Ann,
    k: int,
    rng: np.random.Generator,
    history: list[Ann] | None = None,
    categories: tuple[str, ...] | None = None,
) -> list[QA]:
    """``k`` distinct questions drawn at random (optionally only from ``categories``)."""
    items = generate(ann, history, rng)
    if categories is not None:
        unknown = set(categories) - set(CATEGORIES)
        if unknown:
            raise ValueError(f"unknown VQA categories {sorted(unknown)}; known: {', '.join(CATEGORIES)}")
        items = [q for q in items if q["category"] in categories]
    k = min(k, len(items))
    idx = rng.choice(len(items), size=k, replace=False)
    return [items[int(i)] for i in sorted(idx)]


__all__ = ["CATEGORIES", "TEMPLATES", "VIMA_TEMPLATES", "Template", "VimaTemplate", "generate", "generate_vima", "sample"]
