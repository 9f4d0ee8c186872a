"""Privileged captions built from ``info["annotations"]`` (``annotations.scene_annotation``).

Pure functions over the annotation dicts, so that datasets can regenerate captions from stored
annotations without a simulator.  Three kinds of text, after PERIA's perception pre-training
(Sec. 4.1 / App. F.1):

* :func:`describe_scene` - one frame: objects, sizes, counts, colors and spatial relations;
* :func:`describe_action` - what changed between two consecutive keyframes, worded like the
  oracle's stepwise sub-instructions ("pick up the red block and place it on the blue block");
* :func:`describe_demonstration` - a keyframe sequence: instruction, steps, outcome.

Objects are named the way ``language.describe`` names them for the oracle (fewest attributes that
single an object out: color, then size, then quadrant), so a caption of an oracle step reads the
same as the oracle's sub-instruction.  Extra attribute keys of later domains are used when present:
``letter`` ("the orange letter N"), ``shape`` and ``texture`` ("the red star with stripes").
Wording is deterministic; the schema is documented in ``docs/annotations.md``.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from peria_envs import workspace

Ann = dict[str, Any]
Obj = dict[str, Any]

#: An object "moved" between two keyframes when its centre travelled more than this (metres).
MOVE_TOL = 0.01
#: Kinds that never move on their own and cannot be grasped (kinematic bowls, flat zones).
FIXTURE_KINDS = ("bowl", "zone", "base")
#: Order in which object types are listed; other types follow in order of appearance.
KIND_ORDER = ("block", "bowl", "zone", "letter")
#: Relations that say where an object was put, most specific first (the oracle says "in the red
#: zone" even when the block lands on another block inside the zone).
SUPPORT_RELATIONS = ("in_zone", "in_bowl", "in_base", "on")
#: Phrases the oracle uses for placements that no relation or area names.
FREE_PHRASES = ("on a free spot of the table", "back where it was")


# ====================================================================== small text helpers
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


# ====================================================================== object attributes
def is_vima(obj: Obj) -> bool:
    """A VIMA-BENCH object record (``VimaEnv.put``: shape, texture and role attributes).

    VIMA objects are named by texture and shape ("the polka dot heart"), as the VIMA oracle names
    them; their ``color`` is only the texture's dominant color.
    """
    return bool(obj.get("role")) and bool(obj.get("texture")) and bool(obj.get("shape"))


def shape_display(shape: str) -> str:
    """'heart', 'L-shaped block', 'letter A': the VIMA display name of a shape."""
    try:
        from peria_envs.vima import shapes

        return shapes.spec(shape).display
    except (ImportError, ValueError):
        return str(shape).replace("_", " ")


def noun(obj: Obj) -> str:
    """The object's noun: 'block', 'bowl', 'letter N', 'star' (a VIMA ``shape``)."""
    if obj.get("letter"):
        return f"letter {obj['letter']}"
    if obj.get("shape"):
        return shape_display(str(obj["shape"]))
    return str(obj["kind"])


def type_noun(obj: Obj) -> str:
    """The object's type for counting types: 'block', 'bowl', 'letter', 'star'."""
    if obj.get("letter") or obj.get("kind") == "letter":
        return "letter"
    if obj.get("shape"):
        return shape_display(str(obj["shape"]))
    return str(obj["kind"])


def texture_suffix(obj: Obj) -> str:
    tex = obj.get("texture")
    if is_vima(obj):
        return ""  # the texture leads the phrase instead
    if not tex or tex == obj.get("color"):
        return ""
    tex = str(tex).replace("_", " ")
    return f" {tex}" if tex.startswith("with ") else f" with {tex}"


def phrase(obj: Obj, size: bool = True, n: int = 1) -> str:
    """Full attribute noun phrase without article: 'small red block', 'red stars with stripes'."""
    words = []
    if size and obj.get("size"):
        words.append(str(obj["size"]))
    if is_vima(obj):
        words.append(str(obj["texture"]))
    elif obj.get("color"):
        words.append(str(obj["color"]))
    words.append(plural(noun(obj), n))
    return " ".join(words) + texture_suffix(obj)


def is_movable(obj: Obj) -> bool:
    return obj.get("kind") not in FIXTURE_KINDS


def areas_of(obj: Obj) -> list[str]:
    """Named areas holding the object's footprint centre (recomputed when the key is missing)."""
    if "areas" in obj:
        return list(obj["areas"])
    x, y = obj["position"][:2]
    return workspace.areas_containing(float(x), float(y))


def quadrant(obj: Obj) -> str | None:
    """The first quadrant containing the object, as ``language._quadrant`` picks it."""
    areas = areas_of(obj)
    return next((q for q in workspace.QUADRANTS if q in areas), None)


def corner(obj: Obj) -> str | None:
    areas = areas_of(obj)
    return next((c for c in workspace.CORNERS if c in areas), None)


def _type_key(obj: Obj) -> tuple:
    return (obj.get("kind"), noun(obj), obj.get("texture"))


def name(obj: Obj, objects: list[Obj]) -> str:
    """'the red block', 'the small red block', 'the small red block in the top left area'.

    The same rule as ``language.describe`` (which the oracle's sub-instructions use): color, then
    size when the color is shared, then the quadrant when it singles the object out.
    """
    peers = [o for o in objects if _type_key(o) == _type_key(obj) and o.get("color") == obj.get("color")]
    words = [str(obj["color"])] if obj.get("color") else []
    if is_vima(obj):  # "the polka dot heart" (texture and shape, as the VIMA oracle says)
        words = [str(obj["texture"])]
    if len(peers) > 1 and obj.get("size"):
        words.insert(0, str(obj["size"]))
        peers = [o for o in peers if o.get("size") == obj.get("size")]
    text = "the " + " ".join([*words, noun(obj)]) + texture_suffix(obj)
    if len(peers) > 1:
        quad = quadrant(obj)
        if quad is not None and sum(1 for o in peers if quadrant(o) == quad) == 1:
            text += f" in the {quad}"
    return text


def by_id(ann: Ann) -> dict[str, Obj]:
    return {o["id"]: o for o in ann.get("objects", [])}


def objects_of_type(ann: Ann, type_name: str) -> list[Obj]:
    return [o for o in ann.get("objects", []) if type_noun(o) == type_name]


def types_in_order(objects: list[Obj]) -> list[str]:
    """Distinct object types: blocks, bowls, zones, letters first, then others as they appear."""
    seen = list(dict.fromkeys(type_noun(o) for o in objects))
    return [k for k in KIND_ORDER if k in seen] + [k for k in seen if k not in KIND_ORDER]


# ====================================================================== relations
def relations_of(ann: Ann, kind: str) -> list[tuple[str, str]]:
    return [(r[1], r[2]) for r in ann.get("relations", []) if r[0] == kind]


def support(ann: Ann, obj_id: str) -> tuple[str, str] | None:
    """(relation, other id) saying where ``obj_id`` rests, most specific relation first."""
    rels = [(r[0], r[2]) for r in ann.get("relations", []) if r[1] == obj_id and r[0] in SUPPORT_RELATIONS]
    rels.sort(key=lambda r: SUPPORT_RELATIONS.index(r[0]))
    return rels[0] if rels else None


def stacks(ann: Ann) -> list[list[str]]:
    """Towers of movable objects, bottom to top, from the ``on`` relations (a lone object is a
    tower of one), in the order of their bottom object in the annotation."""
    movable = [o["id"] for o in ann.get("objects", []) if is_movable(o)]
    above: dict[str, str] = {}
    below: dict[str, str] = {}
    for top, bottom in relations_of(ann, "on"):
        if bottom not in above and top not in below:
            above[bottom] = top
            below[top] = bottom
    ids = list(dict.fromkeys(movable + list(above) + list(below)))
    towers = []
    for i in ids:
        if i in below:
            continue
        tower = [i]
        while tower[-1] in above and above[tower[-1]] not in tower:
            tower.append(above[tower[-1]])
        towers.append(tower)
    return towers


def highest_stack(ann: Ann) -> int:
    """Layers of the highest tower (0 when there is nothing stackable)."""
    return max((len(t) for t in stacks(ann)), default=0)


def stack_text(tower: list[str], objects: list[Obj]) -> str:
    """'the red block on the blue block on the green block' (top to bottom)."""
    ids = by_id({"objects": objects})
    return " on ".join(name(ids[i], objects) for i in reversed(tower) if i in ids)


def area_counts(ann: Ann, areas: tuple[str, ...] = workspace.QUADRANTS) -> dict[str, int]:
    return {a: sum(1 for o in ann.get("objects", []) if a in areas_of(o)) for a in areas}


def busiest_areas(ann: Ann) -> tuple[list[str], int]:
    """The quadrants holding the most objects, and that number."""
    counts = area_counts(ann)
    best = max(counts.values(), default=0)
    return [a for a, n in counts.items() if n == best], best


def empty_corners(ann: Ann) -> list[str]:
    counts = area_counts(ann, workspace.CORNERS)
    return [c for c, n in counts.items() if n == 0]


# ====================================================================== scene captions
def describe_scene(ann: Ann) -> str:
    """One-frame caption: counts, colors, sizes, where each object is, stacks, corners.

    Covers the five perception skills of PERIA's encoding-side alignment, in a fixed order and
    wording so that captions of equal scenes are equal strings.
    """
    objects = ann.get("objects", [])
    if not objects:
        return "The table is empty."
    types = types_in_order(objects)
    groups = {t: [o for o in objects if type_noun(o) == t] for t in types}
    total = [count_phrase(len(g), t) for t, g in groups.items()]
    verb = "is" if len(next(iter(groups.values()))) == 1 else "are"
    out = [f"There {verb} {join(total)} on the table."]
    for t, g in groups.items():
        colors = [str(o["texture"]) if is_vima(o) else str(o["color"]) for o in g if o.get("color") or is_vima(o)]
        if colors:
            subject = f"The {t} is" if len(g) == 1 else f"The {plural(t)} are"
            out.append(f"{subject} {color_list(colors)}.")
        sizes = [str(o["size"]) for o in g if o.get("size")]
        if sizes:
            out.append(_size_sentence(t, sizes))
    for o in objects:
        out.append(_object_sentence(o, ann))
    towers = [t for t in stacks(ann) if len(t) > 1]
    if towers:
        texts = [stack_text(t, objects) for t in towers]
        head = "There is 1 stack" if len(towers) == 1 else f"There are {len(towers)} stacks"
        out.append(f"{head}: {'; '.join(texts)}.")
        out.append(f"The highest stack has {highest_stack(ann)} layers.")
    elif any(is_movable(o) for o in objects):
        out.append("No objects are stacked.")
    corners = empty_corners(ann)
    if len(corners) == len(workspace.CORNERS):
        out.append("All four corners are empty.")
    elif corners:
        out.append(capitalize(join([f"the {c}" for c in corners])) + (" is" if len(corners) == 1 else " are") + " empty.")
    else:
        out.append("No corner is empty.")
    areas, n = busiest_areas(ann)
    if n > 0:
        if len(areas) == 1:
            out.append(f"The {areas[0]} has the most objects ({n}).")
        else:
            out.append(capitalize(join([f"the {a}" for a in areas])) + f" have the most objects ({n} each).")
    return " ".join(out)


def _size_sentence(type_name: str, sizes: list[str]) -> str:
    counts = Counter(sizes)
    if len(counts) == 1:
        (size,) = counts
        if len(sizes) == 1:
            return f"The {type_name} is {size}."
        return f"{capitalize(all_of(len(sizes)))} {plural(type_name)} are {size}."
    order = [s for s in ("small", "big") if s in counts] + [s for s in counts if s not in ("small", "big")]
    parts = [f"{counts[s]} {'is' if counts[s] == 1 else 'are'} {s}" for s in order]
    return f"Of the {plural(type_name)}, {join(parts)}."


def _object_sentence(obj: Obj, ann: Ann) -> str:
    objects = ann["objects"]
    ids = by_id(ann)
    subject = capitalize(article(phrase(obj)))
    quad, corn = quadrant(obj), corner(obj)
    where = [f"in the {quad}"] if quad else ["outside the workspace"]
    if corn:
        where.append(f"in the {corn}")
    sup = support(ann, obj["id"])
    if sup is not None and sup[1] in ids:
        rel, other = sup
        where.append(("on " if rel == "on" else "in ") + name(ids[other], objects))
    return f"{subject} is {', '.join(where)}."


# ====================================================================== action captions
@dataclass
class ActionChange:
    """What changed between two keyframes (the structured form of :func:`describe_action`)."""

    moved: list[str] = field(default_factory=list)  # ids that moved, largest displacement first
    displacement: dict[str, float] = field(default_factory=dict)
    primary: str | None = None  # the object the robot most likely carried
    relation: tuple[str, str] | None = None  # where the primary ended: (relation, object id)
    area: str | None = None  # ...or the area / free phrase, when no relation applies


def action_change(before: Ann, after: Ann) -> ActionChange:
    """Which objects moved between two keyframes, and where the primary one went.

    The primary moved object is the one that ended on/in something it was not on/in before (the
    placed block), else the one that travelled farthest; the others moved as a side effect (a
    tower that fell, a pushed neighbour).
    """
    b_ids, a_ids = by_id(before), by_id(after)
    disp = {}
    for i, o in b_ids.items():
        if i in a_ids:
            d = float(np.linalg.norm(np.asarray(a_ids[i]["position"], float) - np.asarray(o["position"], float)))
            if d > MOVE_TOL:
                disp[i] = d
    moved = sorted(disp, key=lambda i: -disp[i])
    change = ActionChange(moved=moved, displacement=disp)
    if not moved:
        return change

    def new_support(i: str) -> tuple[str, str] | None:
        s = support(after, i)
        return s if s is not None and s not in _supports(before, i) else None

    placed = [i for i in moved if new_support(i) is not None]
    change.primary = placed[0] if placed else moved[0]
    change.relation = support(after, change.primary)
    if change.relation is None:
        change.area = _target_area(before, after, change.primary)
    return change


def _supports(ann: Ann, obj_id: str) -> list[tuple[str, str]]:
    return [(r[0], r[2]) for r in ann.get("relations", []) if r[1] == obj_id and r[0] in SUPPORT_RELATIONS]


def _target_area(before: Ann, after: Ann, obj_id: str) -> str:
    """The area phrase for a block put on the table: an area the instruction or the planned
    sub-instruction names and the block is now in, else the quadrant it entered, else a corner or
    side it entered, else the quadrant it is in."""
    now = areas_of(by_id(after)[obj_id])
    was = areas_of(by_id(before)[obj_id])
    planned = before.get("next_subinstruction") or ""
    objects = before.get("objects", [])
    pick = f"pick up {name(by_id(before)[obj_id], objects)} and place it "
    if planned.startswith(pick):
        target = planned[len(pick):]
        if target in FREE_PHRASES:
            return target
    put = f"put {name(by_id(before)[obj_id], objects)} "
    if planned.startswith(put + "to a free spot"):  # the VIMA oracle's "to a free spot in the ..."
        return planned[len(put):]
    for hint in (planned, before.get("instruction") or ""):
        for a in sorted(now, key=len, reverse=True):
            if a in hint:
                return f"in the {a}"
    entered = [a for a in now if a not in was]
    for group in (workspace.QUADRANTS, workspace.CORNERS, workspace.SIDES):
        for a in group:
            if a in entered:
                return f"in the {a}"
    quad = quadrant(by_id(after)[obj_id])
    return f"in the {quad}" if quad else "outside the workspace"


def describe_action(ann_before: Ann, ann_after: Ann) -> str:
    """Action recognition between two keyframes, in the oracle's sub-instruction style.

    Objects are named as they were before the action (as the oracle names them when planning).
    """
    change = action_change(ann_before, ann_after)
    if change.primary is None:
        return "the robot did not move any object"
    objects = ann_before["objects"]
    b_ids = by_id(ann_before)
    subject = name(b_ids[change.primary], objects)
    if change.relation is not None:
        rel, other = change.relation
        target = name(b_ids[other], objects) if other in b_ids else f"the {other}"
        where = ("on " if rel == "on" else "in ") + target
    else:
        where = change.area or "on the table"
    if is_vima(b_ids[change.primary]):  # the VIMA oracle's wording: "put X into Y"
        if change.relation is not None and change.relation[0] == "in_base":
            where = "into " + where[len("in "):]
        elif change.relation is None and change.area and change.area.startswith("in the "):
            where = "to " + where[len("in "):]
        text = f"put {subject} {where}"
    else:
        text = f"pick up {subject} and place it {where}"
    others = [name(b_ids[i], objects) for i in change.moved if i != change.primary]
    if others:
        text += f"; {join(others)} also moved"
    return text


# ====================================================================== demonstrations
def describe_demonstration(anns: list[Ann], success: bool | None = None) -> str:
    """Demonstration understanding: instruction, number of steps, the ordered actions, outcome.

    ``success`` (the env's ``info["success"]``) overrides the outcome otherwise inferred from the
    last annotation (the oracle has no step left and every object is still in the workspace).
    """
    if not anns:
        return "There is no demonstration."
    first, last = anns[0], anns[-1]
    lines = [f"Instruction: {first.get('instruction') or '(none)'}"]
    n = len(anns) - 1
    if n == 0:
        lines.append("The robot took no steps.")
    else:
        lines.append(f"The robot took {count_phrase(n, 'step')}:")
        for k in range(n):
            lines.append(f"{k + 1}. {describe_action(anns[k], anns[k + 1])}.")
    moved = moved_objects(anns)
    lines.append(f"In total {count_phrase(len(moved), 'object')} moved.")
    lines.append("Outcome: " + outcome(last, success))
    return "\n".join(lines)


def outcome(ann: Ann, success: bool | None = None) -> str:
    """Final-state summary: stacks, blocks in bowls/zones, and whether the task looks done."""
    objects = ann.get("objects", [])
    ids = by_id(ann)
    facts = [stack_text(t[-1:], objects) + " is on " + stack_text(t[:-1], objects) for t in stacks(ann) if len(t) > 1]
    for rel in ("in_bowl", "in_zone", "in_base"):
        for a, b in relations_of(ann, rel):
            if a in ids and b in ids:
                facts.append(f"{name(ids[a], objects)} is in {name(ids[b], objects)}")
    text = capitalize("; ".join(facts)) + ". " if facts else "No object is on or in another object. "
    if success is None:
        done = ann.get("next_subinstruction") is None
        off = [o for o in objects if is_movable(o) and not areas_of(o)]
        if done and not off:
            return text + "The task is complete."
        if done:
            return text + "The task cannot be finished: an object has left the workspace."
        return text + f"The task is not finished; the next step would be: {ann['next_subinstruction']}."
    return text + ("The task is complete." if success else "The task is not finished.")


def moved_objects(anns: list[Ann]) -> list[str]:
    """Ids of every object displaced at some step of the sequence, in order of first move."""
    out: list[str] = []
    for a, b in zip(anns, anns[1:]):
        for i in action_change(a, b).moved:
            if i not in out:
                out.append(i)
    return out


def manipulated_objects(anns: list[Ann]) -> list[str]:
    """Ids of the objects the robot carried (the primary moved object of each step), in order."""
    out: list[str] = []
    for a, b in zip(anns, anns[1:]):
        p = action_change(a, b).primary
        if p is not None and p not in out:
            out.append(p)
    return out


__all__ = [
    "ActionChange",
    "action_change",
    "describe_action",
    "describe_demonstration",
    "describe_scene",
    "manipulated_objects",
    "moved_objects",
    "name",
    "outcome",
]
