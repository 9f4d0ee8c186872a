"""Action captions (:func:`describe_action`): what changed between two keyframes, worded like the oracle."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from peria_envs import workspace
from peria_envs.captions.objects import Ann, areas_of, by_id, is_vima, name, quadrant
from peria_envs.captions.relations import SUPPORT_RELATIONS, support
from peria_envs.captions.words import join

#: An object "moved" between two keyframes when its centre travelled more than this (metres).
MOVE_TOL = 0.01
#: Phrases the oracle uses for placements that no relation or area names.
FREE_PHRASES = ("on a free spot of the table", "back where it was")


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
