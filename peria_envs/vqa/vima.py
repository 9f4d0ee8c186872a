"""VIMA-BENCH questions: shapes and textures (the shape in an area, the texture of a shape, counts, bases)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from peria_envs import captions as cap
from peria_envs import workspace

Ann = dict[str, Any]
QA = dict[str, Any]


# ====================================================================== VIMA shapes and textures
@dataclass(frozen=True)
class VimaTemplate:
    """A shape/texture question of VIMA scenes; ``slot`` names what fills ``{slot}`` in it."""

    category: str
    question: str
    answer_type: str
    slot: str | None  # "area", "shape", "texture", "base" or None
    answer: Callable[[Ann, str], tuple[str, Any]]


def _vima(ann: Ann) -> list[dict]:
    return [o for o in ann.get("objects", []) if cap.is_vima(o)]


def _vima_dragged(ann: Ann) -> list[dict]:
    return [o for o in _vima(ann) if cap.is_movable(o)]


def _shape_in_area(ann: Ann, area: str) -> tuple[str, Any]:
    objs = [o for o in _vima(ann) if area in cap.areas_of(o)]
    if not objs:
        return f"There is no object in the {area}.", []
    names = [cap.noun(o) for o in objs]
    if len(objs) == 1:
        return f"The object in the {area} is {cap.article(names[0])}.", names
    return f"The objects in the {area} are {cap.join([cap.article(n) for n in names])}.", names


def _texture_of_shape(ann: Ann, shape: str) -> tuple[str, Any]:
    objs = [o for o in _vima(ann) if cap.noun(o) == shape]
    if not objs:
        return f"There is no {shape} on the table.", []
    tex = [str(o["texture"]) for o in objs]
    if len(objs) == 1:
        return f"The {shape} is {tex[0]}.", tex
    return f"The {cap.plural(shape)} are {cap.color_list(tex)}.", tex


def _textures(ann: Ann, _slot: str) -> tuple[str, Any]:
    objs = _vima_dragged(ann)
    if not objs:
        return "There are no movable objects on the table.", []
    tex = list(dict.fromkeys(str(o["texture"]) for o in objs))
    if len(tex) == 1:
        return f"All the movable objects are {tex[0]}.", tex
    return f"The movable objects are {cap.join(tex)}.", tex


def _count_shape(ann: Ann, shape: str) -> tuple[str, Any]:
    n = sum(1 for o in _vima(ann) if cap.noun(o) == shape)
    if n == 1:
        return f"There is 1 {shape} on the table.", 1
    return f"There are {cap.count_phrase(n, shape)} on the table.", n


def _count_texture(ann: Ann, texture: str) -> tuple[str, Any]:
    objs = [o for o in _vima(ann) if str(o["texture"]) == texture]
    if not objs:
        return f"No object has the {texture} texture.", 0
    names = [cap.noun(o) for o in objs]
    verb = "has" if len(objs) == 1 else "have"
    return f"{cap.count_phrase(len(objs), 'object')} {verb} the {texture} texture: {cap.join([cap.article(n) for n in names])}.", len(objs)


def _in_base(ann: Ann, base: str) -> tuple[str, Any]:
    ids = cap.by_id(ann)
    objects = ann.get("objects", [])
    bases = [o for o in _vima(ann) if not cap.is_movable(o) and cap.phrase(o) == base]
    inside = [a for a, b in cap.relations_of(ann, "in_base") if any(b == x["id"] for x in bases) and a in ids]
    if not inside:
        return f"There are 0 objects in the {base}.", 0
    names = [cap.name(ids[i], objects) for i in inside]
    head = "There is 1 object" if len(inside) == 1 else f"There are {len(inside)} objects"
    return f"{head} in the {base}: {cap.join(names)}.", len(inside)


VIMA_TEMPLATES: tuple[VimaTemplate, ...] = (
    VimaTemplate("object recognition", "What is the shape of the object in the {area}?", "open", "area", _shape_in_area),
    VimaTemplate("color recognition", "What texture is the {shape}?", "open", "shape", _texture_of_shape),
    VimaTemplate("color recognition", "What are the textures of the movable objects?", "open", None, _textures),
    VimaTemplate("number counting", "How many {shape}s are on the table?", "open", "shape", _count_shape),
    VimaTemplate("number counting", "How many objects have the {texture} texture?", "open", "texture", _count_texture),
    VimaTemplate("number counting", "How many objects are in the {base}?", "open", "base", _in_base),
)


def _vima_slot(ann: Ann, slot: str, rng: np.random.Generator | None) -> str | None:
    """A value for a VIMA question slot taken from the scene (the first one without ``rng``)."""
    objs = _vima(ann)
    if slot == "area":
        values = [q for q in workspace.QUADRANTS if any(q in cap.areas_of(o) for o in objs)]
    elif slot == "shape":
        values = list(dict.fromkeys(cap.noun(o) for o in objs if cap.is_movable(o)))
    elif slot == "texture":
        values = list(dict.fromkeys(str(o["texture"]) for o in objs if cap.is_movable(o)))
    elif slot == "base":
        values = list(dict.fromkeys(cap.phrase(o) for o in objs if not cap.is_movable(o)))
    else:
        raise ValueError(f"unknown VIMA question slot {slot!r}")
    if not values:
        return None
    return values[int(rng.integers(len(values)))] if rng is not None else values[0]


def generate_vima(ann: Ann, rng: np.random.Generator | None = None) -> list[QA]:
    """Shape and texture questions of a VIMA scene (empty for scenes without VIMA objects).

    Slots are filled from the scene, so every question is about something present.
    """
    if not _vima(ann):
        return []
    out = []
    for t in VIMA_TEMPLATES:
        value = _vima_slot(ann, t.slot, rng) if t.slot else ""
        if value is None:
            continue
        answer, val = t.answer(ann, value)
        question = t.question.format(**{t.slot: value}) if t.slot else t.question
        if t.slot == "shape" and question.startswith("How many"):
            question = f"How many {cap.plural(value)} are on the table?"
        out.append({"category": t.category, "question": question, "answer": answer,
                    "answer_type": t.answer_type, "value": val})
    return out
