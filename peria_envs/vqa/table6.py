"""The Table 6 questions (PERIA App. F.1): five capabilities x four templates, answered from the annotation."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from peria_envs import captions as cap
from peria_envs import workspace

Ann = dict[str, Any]

CATEGORIES = (
    "object recognition",
    "color recognition",
    "size identification",
    "number counting",
    "spatial relationship",
)


@dataclass(frozen=True)
class Template:
    category: str
    question: str  # Table 6 wording; "{color}" is the only slot
    answer_type: str  # "open" | "yes/no"
    needs_history: bool
    answer: Callable[..., tuple[str, Any]]


# ====================================================================== helpers
def _blocks(ann: Ann) -> list[dict]:
    return [o for o in ann.get("objects", []) if o.get("kind") == "block"]


def _yes(flag: bool, text: str) -> str:
    return ("Yes, " if flag else "No, ") + text


def _names(ids: list[str], ann_ids: dict, objects: list[dict]) -> list[str]:
    return [cap.name(ann_ids[i], objects) for i in ids if i in ann_ids]


def _size_summary(blocks: list[dict]) -> str:
    """'4 blocks are small (2 gray, red and yellow) and 2 are big (blue and red)'."""
    by_size: dict[str, list[str]] = {}
    for b in blocks:
        by_size.setdefault(str(b.get("size")), []).append(str(b.get("color")))
    order = [s for s in ("small", "big") if s in by_size] + [s for s in by_size if s not in ("small", "big")]
    parts = []
    for k, s in enumerate(order):
        n = len(by_size[s])
        noun = cap.count_phrase(n, "block") + (" is" if n == 1 else " are") if k == 0 else f"{n} {'is' if n == 1 else 'are'}"
        parts.append(f"{noun} {s} ({cap.color_list(by_size[s])})")
    return cap.join(parts)


# ====================================================================== object recognition
def _identify_all(ann: Ann, frames: list[Ann], color: str) -> tuple[str, Any]:
    objects = ann.get("objects", [])
    if not objects:
        return "There are no objects on the table.", []
    descs = [cap.phrase(o) for o in objects]
    counts = Counter(descs)
    groups = list(dict.fromkeys(descs))
    by_desc = {cap.phrase(o): o for o in objects}
    parts = [cap.article(g) if counts[g] == 1 else f"{counts[g]} {cap.phrase(by_desc[g], n=counts[g])}" for g in groups]
    return f"The objects on the table are {cap.join(parts)}.", descs


def _movable(ann: Ann, frames: list[Ann], color: str) -> tuple[str, Any]:
    objects = ann.get("objects", [])
    movable = [o for o in objects if cap.is_movable(o)]
    fixed = [o for o in objects if not cap.is_movable(o)]
    if not movable:
        if not objects:
            return "No, the table is empty.", False
        return "No, " + cap.join([cap.plural(t) for t in cap.types_in_order(fixed)]) + " cannot be moved.", False
    types = cap.types_in_order(movable)
    what = cap.join([cap.count_phrase(len(cap.objects_of_type({"objects": movable}, t)), t) for t in types])
    text = f"Yes, {what} can be picked up and moved"
    if fixed:
        text += "; the " + cap.join([cap.plural(t) for t in cap.types_in_order(fixed)]) + " stay in place"
    return text + ".", True


def _n_types(ann: Ann, frames: list[Ann], color: str) -> tuple[str, Any]:
    types = cap.types_in_order(ann.get("objects", []))
    if not types:
        return "There are no objects on the table.", 0
    if len(types) == 1:
        return f"There is 1 type of object: {cap.plural(types[0])}.", 1
    return f"There are {len(types)} types of objects: {cap.join([cap.plural(t) for t in types])}.", len(types)


def _letter(ann: Ann, frames: list[Ann], color: str) -> tuple[str, Any]:
    letters = [o for o in ann.get("objects", []) if cap.type_noun(o) == "letter"]
    if not letters:
        return "No, there are no letters on the table.", False
    names = [str(o["letter"]) if o.get("letter") else "?" for o in letters]
    if len(letters) == 1:
        return f"Yes, the letter {names[0]} appears on the table.", True
    return f"Yes, the letters {cap.join(names)} appear on the table.", True


# ====================================================================== color recognition
def _block_colors(ann: Ann, frames: list[Ann], color: str) -> tuple[str, Any]:
    blocks = _blocks(ann)
    if not blocks:
        return "There are no blocks on the table.", []
    colors = list(dict.fromkeys(str(b.get("color")) for b in blocks))
    if len(blocks) == 1:
        return f"The block is {colors[0]}.", colors
    if len(colors) == 1:
        return f"All the blocks are {colors[0]}.", colors
    return f"The blocks are {cap.join(colors)}.", colors


def _manipulating(ann: Ann, frames: list[Ann], color: str) -> tuple[str, Any]:
    blocks = _blocks(ann)
    if not any(b.get("color") == color for b in blocks):
        return f"No, there are no {color} blocks on the table.", False
    if len(frames) < 2:
        return f"No, the robot has not manipulated any {color} block yet.", False
    before = frames[-2]
    change = cap.action_change(before, ann)
    ids = cap.by_id(before)
    if change.primary is None:
        return "No, the robot did not move any object in the last step.", False
    obj = ids[change.primary]
    carried = cap.name(obj, before["objects"])
    if obj.get("kind") == "block" and obj.get("color") == color:
        return f"Yes, the robot is manipulating {carried}.", True
    return f"No, the robot is manipulating {carried}.", False


def _n_colors(ann: Ann, frames: list[Ann], color: str) -> tuple[str, Any]:
    blocks = _blocks(ann)
    if not blocks:
        return "There are no blocks on the table, so there are no block colors.", 0
    colors = list(dict.fromkeys(str(b.get("color")) for b in blocks))
    if len(colors) == 1:
        return f"There is 1 color: {colors[0]}.", 1
    return f"There are {len(colors)} colors: {cap.join(colors)}.", len(colors)


def _duplicated(ann: Ann, frames: list[Ann], color: str) -> tuple[str, Any]:
    blocks = _blocks(ann)
    if not blocks:
        return "No, there are no blocks on the table.", False
    counts = Counter(str(b.get("color")) for b in blocks)
    dup = [c for c in dict.fromkeys(str(b.get("color")) for b in blocks) if counts[c] > 1]
    if not dup:
        if len(blocks) == 1:
            return "No, there is only one block.", False
        return "No, every block has a different color.", False
    parts = [f"{counts[c]} blocks are {c}" if k == 0 else f"{counts[c]} are {c}" for k, c in enumerate(dup)]
    return f"Yes, {cap.join(parts)}.", True


# ====================================================================== size identification
def _sizes(ann: Ann, frames: list[Ann], color: str) -> tuple[str, Any]:
    blocks = _blocks(ann)
    if not blocks:
        return "There are no blocks on the table.", {}
    counts = Counter(str(b.get("size")) for b in blocks)
    if len(counts) == 1:
        (size,) = counts
        if len(blocks) == 1:
            return f"The block is {size}.", dict(counts)
        return f"{cap.capitalize(cap.all_of(len(blocks)))} blocks are {size}.", dict(counts)
    return f"{cap.capitalize(_size_summary(blocks))}.", dict(counts)


def _same_size(ann: Ann, frames: list[Ann], color: str) -> tuple[str, Any]:
    blocks = _blocks(ann)
    if not blocks:
        return "No, there are no blocks on the table.", False
    sizes = {str(b.get("size")) for b in blocks}
    if len(sizes) == 1:
        if len(blocks) == 1:
            return f"Yes, there is only one block and it is {sizes.pop()}.", True
        return f"Yes, all the blocks are {sizes.pop()}.", True
    return f"No, {_size_summary(blocks)}.", False


def _n_sizes(ann: Ann, frames: list[Ann], color: str) -> tuple[str, Any]:
    blocks = _blocks(ann)
    if not blocks:
        return "There are no blocks on the table.", 0
    sizes = list(dict.fromkeys(str(b.get("size")) for b in blocks))
    sizes.sort(key=lambda s: ("small", "big").index(s) if s in ("small", "big") else 2)
    if len(sizes) == 1:
        return f"There is 1 size: all the blocks are {sizes[0]}.", 1
    return f"There are {len(sizes)} different sizes: {cap.join(sizes)}.", len(sizes)


def _relocated_same_size(ann: Ann, frames: list[Ann], color: str) -> tuple[str, Any]:
    ids = cap.by_id(ann)
    carried = [i for i in cap.manipulated_objects(frames) if ids.get(i, {}).get("kind") == "block"]
    if not carried:
        return "No, the robot has not relocated any block yet.", False
    sizes = [str(ids[i].get("size")) for i in carried]
    if len(carried) == 1:
        return f"Yes, the robot relocated only one block, {cap.name(ids[carried[0]], ann['objects'])}.", True
    counts = Counter(sizes)
    if len(counts) == 1:
        return f"Yes, {cap.all_of(len(carried))} relocated blocks are {sizes[0]}.", True
    parts = [f"{counts[s]} {s} {cap.plural('block', counts[s])}" for s in dict.fromkeys(sizes)]
    return f"No, the robot relocated {cap.join(parts)}.", False


# ====================================================================== number counting
def _n_blocks(ann: Ann, frames: list[Ann], color: str) -> tuple[str, Any]:
    n = len(_blocks(ann))
    if n == 0:
        return "There are no blocks on the table.", 0
    if n == 1:
        return "There is 1 block on the table.", 1
    return f"There are {n} blocks on the table.", n


def _most_numerous(ann: Ann, frames: list[Ann], color: str) -> tuple[str, Any]:
    objects = ann.get("objects", [])
    if not objects:
        return "There are no objects on the table.", []
    counts = {t: len(cap.objects_of_type(ann, t)) for t in cap.types_in_order(objects)}
    best = max(counts.values())
    top = [t for t, n in counts.items() if n == best]
    if len(counts) == 1:
        return f"The {cap.plural(top[0], best)}: all {cap.count_phrase(best, 'object')} on the table are {cap.plural(top[0], best)}.", top
    if len(top) == 1:
        rest = cap.join([cap.count_phrase(n, t) for t, n in counts.items() if t != top[0]])
        return f"The {cap.plural(top[0], best)}: there are {cap.count_phrase(best, top[0])}, against {rest}.", top
    return f"{cap.capitalize(cap.join([cap.plural(t) for t in top]))} are tied with {best} each.", top


def _in_bowls(ann: Ann, frames: list[Ann], color: str) -> tuple[str, Any]:
    objects = ann.get("objects", [])
    ids = cap.by_id(ann)
    bowls = [o for o in objects if o.get("kind") == "bowl"]
    if not bowls:
        return "There are no bowls on the table, so there are 0 blocks in bowls.", 0
    pairs = [(a, b) for a, b in cap.relations_of(ann, "in_bowl") if a in ids and b in ids]
    n = len({a for a, _ in pairs})
    if n == 0:
        return "There are 0 blocks in bowls: every bowl is empty.", 0
    per_bowl = Counter(b for _, b in pairs)
    parts = [f"{per_bowl[b]} in {cap.name(ids[b], objects)}" for b in dict.fromkeys(b for _, b in pairs)]
    head = "There is 1 block in a bowl" if n == 1 else f"There are {n} blocks in bowls"
    return f"{head}: {cap.join(parts)}.", n


def _moved_total(ann: Ann, frames: list[Ann], color: str) -> tuple[str, Any]:
    moved = cap.moved_objects(frames)
    if not moved:
        return "0: no object has been moved yet.", 0
    ids = cap.by_id(frames[0])
    names = _names(moved, ids, frames[0]["objects"])
    obj = "object was" if len(moved) == 1 else "objects were"
    return f"{len(moved)} {obj} moved in total: {cap.join(names)}.", len(moved)


# ====================================================================== spatial relationship
def _empty_corners(ann: Ann, frames: list[Ann], color: str) -> tuple[str, Any]:
    corners = cap.empty_corners(ann)
    if not corners:
        return "None: every corner of the table has an object.", []
    if len(corners) == len(workspace.CORNERS):
        return "All four corners of the table have no objects.", corners
    names = cap.join([f"the {c}" for c in corners])
    return f"{cap.capitalize(names)} {'has' if len(corners) == 1 else 'have'} no objects.", corners


def _stacked(ann: Ann, frames: list[Ann], color: str) -> tuple[str, Any]:
    objects = ann.get("objects", [])
    towers = [t for t in cap.stacks(ann) if len(t) > 1]
    if not towers:
        return "No, no objects are stacked on top of each other.", False
    texts = [cap.stack_text(t, objects) for t in towers]
    if len(towers) == 1:
        return f"Yes, there is 1 stack: {texts[0]}.", True
    return f"Yes, there are {len(towers)} stacks: {'; '.join(texts)}.", True


def _busiest(ann: Ann, frames: list[Ann], color: str) -> tuple[str, Any]:
    areas, n = cap.busiest_areas(ann)
    if n == 0:
        return "There are no objects on the table.", []
    if len(areas) == 1:
        return f"The {areas[0]} has the most objects ({n}).", areas
    return f"{cap.capitalize(cap.join([f'the {a}' for a in areas]))} are tied with {n} objects each.", areas


def _layers(ann: Ann, frames: list[Ann], color: str) -> tuple[str, Any]:
    n = cap.highest_stack(ann)
    if n == 0:
        return "0: there are no objects that can be stacked.", 0
    if n == 1:
        return "1: no objects are stacked, every object stands alone.", 1
    return f"The highest stack has {n} layers.", n


TEMPLATES: tuple[Template, ...] = (
    Template("object recognition", "Can you identify all the objects on the table?", "open", False, _identify_all),
    Template("object recognition", "Are there any objects that are movable on the table?", "yes/no", False, _movable),
    Template("object recognition", "How many different types of objects are on the table?", "open", False, _n_types),
    Template("object recognition", "Does the letter appear on the table?", "yes/no", False, _letter),
    Template("color recognition", "What are the colors of the blocks?", "open", False, _block_colors),
    Template("color recognition", "Is the robot manipulating any of the {color} blocks?", "yes/no", True, _manipulating),
    Template("color recognition", "How many colors are there in blocks on the table?", "open", False, _n_colors),
    Template("color recognition", "Are the colors of the blocks on the desktop duplicated?", "yes/no", False, _duplicated),
    Template("size identification", "Can you tell the size of all the blocks on the table?", "open", False, _sizes),
    Template("size identification", "Are the blocks the same size?", "yes/no", False, _same_size),
    Template("size identification", "How many different-sized blocks?", "open", False, _n_sizes),
    Template("size identification", "Are the blocks relocated by the robot identical in size?", "yes/no", True, _relocated_same_size),
    Template("number counting", "How many blocks are on the table?", "open", False, _n_blocks),
    Template("number counting", "Which item has the highest number of different objects?", "open", False, _most_numerous),
    Template("number counting", "Can you identify the number of blocks in bowls?", "open", False, _in_bowls),
    Template("number counting", "How many objects were moved in total in a demonstration?", "open", True, _moved_total),
    Template("spatial relationship", "Which corners of the table have no objects?", "open", False, _empty_corners),
    Template("spatial relationship", "Are there objects stacked on top of each other?", "yes/no", False, _stacked),
    Template("spatial relationship", "Which area of the table has the most objects?", "open", False, _busiest),
    Template("spatial relationship", "How many layers is the highest stack of objects?", "open", False, _layers),
)
