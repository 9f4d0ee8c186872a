"""Natural-language names for objects and the stepwise sub-instructions of the oracles.

Objects are named by the fewest attributes that single them out in the current scene (color,
then size, then the quadrant they are in), the way the paper's sub-instructions read:
"pick up the red block and place it on the blue block".
"""

from __future__ import annotations

from peria_envs import workspace


def _quadrant(obj) -> str | None:
    return workspace.quadrant_containing(*obj.xy())


def describe(obj, scene_objects) -> str:
    """'the red block', 'the small red block', 'the small red block in the top left area'."""
    same_kind = [o for o in scene_objects if o.kind == obj.kind]
    noun = obj.kind
    attrs = [obj.color]
    peers = [o for o in same_kind if o.color == obj.color]
    if len(peers) > 1 and obj.size is not None:
        attrs.insert(0, obj.size)
        peers = [o for o in peers if o.size == obj.size]
    text = f"the {' '.join(attrs)} {noun}"
    if len(peers) > 1:
        quad = _quadrant(obj)
        if quad is not None and sum(1 for o in peers if _quadrant(o) == quad) == 1:
            text += f" in the {quad}"
    return text


def pick_place_instruction(obj, target_phrase: str, scene_objects) -> str:
    return f"pick up {describe(obj, scene_objects)} and place it {target_phrase}"


def on_phrase(target, scene_objects) -> str:
    return f"on {describe(target, scene_objects)}"


def in_phrase(target, scene_objects) -> str:
    return f"in {describe(target, scene_objects)}"


def area_phrase(area_name: str) -> str:
    return f"in the {area_name}"
