"""Relations and stacks read off an annotation: what supports what, towers, crowded areas."""

from __future__ import annotations

from peria_envs import workspace
from peria_envs.captions.objects import Ann, Obj, areas_of, by_id, is_movable, name

#: Relations that say where an object was put, most specific first (the oracle says "in the red
#: zone" even when the block lands on another block inside the zone).
SUPPORT_RELATIONS = ("in_zone", "in_bowl", "in_base", "on")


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
