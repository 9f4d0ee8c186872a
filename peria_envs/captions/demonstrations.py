"""Demonstration captions: a keyframe sequence as instruction, steps and outcome."""

from __future__ import annotations

from peria_envs.captions.actions import action_change, describe_action
from peria_envs.captions.objects import Ann, areas_of, by_id, is_movable, name
from peria_envs.captions.relations import relations_of, stack_text, stacks
from peria_envs.captions.words import capitalize, count_phrase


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
