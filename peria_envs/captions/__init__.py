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

One module per kind of knowledge: ``words`` (lists, plurals, counts), ``objects`` (naming an object),
``relations`` (supports, stacks, areas), ``scene``, ``actions`` and ``demonstrations`` (the three
kinds of caption).  Everything is importable from ``peria_envs.captions``.
"""

from __future__ import annotations

from peria_envs.captions.actions import (
    FREE_PHRASES,
    MOVE_TOL,
    ActionChange,
    action_change,
    describe_action,
)
from peria_envs.captions.demonstrations import (
    describe_demonstration,
    manipulated_objects,
    moved_objects,
    outcome,
)
from peria_envs.captions.objects import (
    FIXTURE_KINDS,
    KIND_ORDER,
    Ann,
    Obj,
    areas_of,
    by_id,
    corner,
    is_movable,
    is_vima,
    name,
    noun,
    objects_of_type,
    phrase,
    quadrant,
    shape_display,
    texture_suffix,
    type_noun,
    types_in_order,
)
from peria_envs.captions.relations import (
    SUPPORT_RELATIONS,
    area_counts,
    busiest_areas,
    empty_corners,
    highest_stack,
    relations_of,
    stack_text,
    stacks,
    support,
)
from peria_envs.captions.scene import (
    describe_scene,
)
from peria_envs.captions.words import (
    all_of,
    article,
    capitalize,
    color_list,
    count_phrase,
    join,
    plural,
)

__all__ = [
    "ActionChange",
    "Ann",
    "FIXTURE_KINDS",
    "FREE_PHRASES",
    "KIND_ORDER",
    "MOVE_TOL",
    "Obj",
    "SUPPORT_RELATIONS",
    "action_change",
    "all_of",
    "area_counts",
    "areas_of",
    "article",
    "busiest_areas",
    "by_id",
    "capitalize",
    "color_list",
    "corner",
    "count_phrase",
    "describe_action",
    "describe_demonstration",
    "describe_scene",
    "empty_corners",
    "highest_stack",
    "is_movable",
    "is_vima",
    "join",
    "manipulated_objects",
    "moved_objects",
    "name",
    "noun",
    "objects_of_type",
    "outcome",
    "phrase",
    "plural",
    "quadrant",
    "relations_of",
    "shape_display",
    "stack_text",
    "stacks",
    "support",
    "texture_suffix",
    "type_noun",
    "types_in_order",
]
