"""Scene captions (:func:`describe_scene`): objects, sizes, counts, colours and relations of one frame."""

from __future__ import annotations

from collections import Counter

from peria_envs import workspace
from peria_envs.captions.objects import (
    Ann,
    Obj,
    by_id,
    corner,
    is_movable,
    is_vima,
    name,
    phrase,
    quadrant,
    type_noun,
    types_in_order,
)
from peria_envs.captions.relations import busiest_areas, empty_corners, highest_stack, stack_text, stacks, support
from peria_envs.captions.words import all_of, article, capitalize, color_list, count_phrase, join, plural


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
