"""The Blocks&Bowls oracles: the steps every task builds on and one planner per task family.

Each planner reads the task's state queries (``env.targets()``, ``env.groups()``,
``env.pure_towers(...)`` ...) and the block relations, and returns the next pick-and-place step;
``docs/tasks.md`` describes what each one does.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

from peria_envs import language, relations, workspace
from peria_envs.oracles import geometry
from peria_envs.oracles.base import Oracle, OracleStep
from peria_envs.workspace import Area, LayoutError


class BlocksBowlsOracle(Oracle):
    """The steps of the Blocks&Bowls planners: stack, put into, put in a region, clear."""

    def pick(self, block: Any) -> tuple[np.ndarray, float]:
        return block.xy(), geometry.grasp_yaw(block, self.env.objects)

    def step_stack(self, block: Any, target: Any) -> OracleStep:
        objects = self.env.objects
        pick_xy, pick_yaw = self.pick(block)
        base = geometry.face_yaw(target) + (pick_yaw - geometry.face_yaw(block))
        tcp_z = geometry.top_z(target) + block.edge / 2
        yaw = geometry.place_yaw(target.xy(), objects, exclude=(block, target), tcp_z=tcp_z, base=base)
        action = geometry.pick_place_action(pick_xy, pick_yaw, target.xy(), yaw)
        text = language.pick_place_instruction(block, language.on_phrase(target, objects), objects)
        return OracleStep(action, text, block.id, target.id)

    def step_into(self, block: Any, container: Any, offset: tuple[float, float] = (0.0, 0.0)) -> OracleStep:
        objects = self.env.objects
        pick_xy, pick_yaw = self.pick(block)
        place = container.xy() + np.asarray(offset)
        yaw = geometry.place_yaw(place, objects, exclude=(block, container), tcp_z=0.03)
        action = geometry.pick_place_action(pick_xy, pick_yaw, place, yaw)
        text = language.pick_place_instruction(block, language.in_phrase(container, objects), objects)
        return OracleStep(action, text, block.id, container.id)

    def step_to_region(
        self, block: Any, region: Area, phrase: str | None = None, order: str = "pack"
    ) -> OracleStep | None:
        objects = self.env.objects
        spot = geometry.free_spot(region, block.edge, objects, exclude=(block,), order=order)
        if spot is None:
            return None
        pick_xy, pick_yaw = self.pick(block)
        yaw = geometry.place_yaw(spot, objects, exclude=(block,), tcp_z=block.edge / 2)
        action = geometry.pick_place_action(pick_xy, pick_yaw, spot, yaw)
        phrase = phrase or language.area_phrase(region.name)
        text = language.pick_place_instruction(block, phrase, objects)
        return OracleStep(action, text, block.id, region.name)

    def step_clear(self, block: Any, keep_out: tuple[Area, ...] = ()) -> OracleStep | None:
        """Move the top of whatever stands on ``block`` to free table space (outside ``keep_out``)."""
        top = self.env.topmost_above(block)
        for region in free_regions(keep_out):
            step = self.step_to_region(top, region, phrase="on a free spot of the table")
            if step is not None:
                return step
        return None


def free_regions(keep_out: tuple[Area, ...]) -> list[Area]:
    """The quadrants, those clear of ``keep_out`` first."""
    cands = [workspace.AREAS[q] for q in workspace.QUADRANTS]
    return [r for r in cands if not any(_overlaps(r, k) for k in keep_out)] + cands


def _overlaps(a: Area, b: Area) -> bool:
    return a.x_min < b.x_max and b.x_min < a.x_max and a.y_min < b.y_max and b.y_min < a.y_max


# ---------------------------------------------------------------------------------- Move family
#: how far (per axis) from its start a block put "back where it was" may land: the free spot nearest
#: the start within this is taken
HOME_SLACK = 0.015


class MoveOracle(BlocksBowlsOracle):
    """Into ``env.region``: the biggest clear pending block first; a full region gets a stack."""

    def plan(self) -> OracleStep | None:
        env = self.env
        pending = [b for b in env.targets() if not env.in_region(b, env.region)]
        clear = [b for b in pending if env.is_clear(b)]
        if not clear:
            return self.step_clear(pending[0], keep_out=(env.region,)) if pending else None
        block = max(clear, key=lambda b: (b.edge, -np.linalg.norm(b.xy() - np.array(env.region.center))))
        step = self.step_to_region(block, env.region)
        if step is None:  # region full: stack on a clear block already inside
            bases = [b for b in env.blocks() if env.in_region(b, env.region) and env.is_clear(b) and b.edge >= block.edge]
            if bases:
                return self.step_stack(block, bases[0])
        return step


class MoveColorOracle(MoveOracle):
    """As :class:`MoveOracle`, then any distractor someone moved goes back where it started."""

    def plan(self) -> OracleStep | None:
        step = super().plan()
        if step is not None:
            return step
        env = self.env
        for b in env.distractors_out_of_place():
            if env.is_clear(b):
                x, y = env.start_xy[b.id]
                # the region holds the block's whole footprint; its centre may land up to HOME_SLACK
                # from the start on each axis, inside the task's 3 cm "in place" rule
                r = b.edge / 2 + geometry.FREE_SPOT_MARGIN + HOME_SLACK
                home = Area("its place", x - r, x + r, y - r, y + r)
                step = self.step_to_region(b, home, phrase="back where it was", order="center")
                if step is not None:
                    return step
        return None


# --------------------------------------------------------------------------------- Stack family
class GroupStackOracle(BlocksBowlsOracle):
    """Each group of ``env.groups()`` into one standing tower (in ``env.region`` where it has one)."""

    def plan(self) -> OracleStep | None:
        env = self.env
        region = env.region
        for group in env.groups():
            if len(group) <= 1 and region is None:
                continue
            ids = {b.id for b in group}
            towers = env.pure_towers(group)
            if towers and max(len(t) for t in towers) == len(group):
                continue
            if not towers:
                # no usable base: bring a clear group block (biggest first) to the region, or clear one
                clear = [b for b in group if env.is_clear(b)]
                if region is not None and clear:
                    return self.step_to_region(max(clear, key=lambda b: b.edge), region, order="center")
                return self.step_clear(group[0], keep_out=(region,) if region else ())
            # the tallest tower; among equals the one farthest from the robot, so that the arm never
            # reaches over a tower to fetch a block behind it
            base = max(towers, key=lambda t: (len(t), round(float(t[0].xy()[0]), 2), t[0].edge))
            movable = [b for b in group if b.id not in {x.id for x in base} and env.is_clear(b)]
            movable = [b for b in movable if not self.blocks_foreign(b, ids)]
            if movable:
                block = max(movable, key=lambda b: (b.edge, -_index(b)))
                return self.step_stack(block, base[-1])
            # every remaining group block is buried: clear the shortest burying tower
            buried = [b for b in group if b.id not in {x.id for x in base}]
            return self.step_clear(buried[0], keep_out=(region,) if region else ())
        return None

    def blocks_foreign(self, block: Any, ids: set[str]) -> bool:
        """Whether moving ``block`` would disturb another group (no task says so yet)."""
        return False


def _index(obj: Any) -> int:
    return int(obj.id.rsplit("_", 1)[-1])


class AlternateColorsOracle(BlocksBowlsOracle):
    """One tower whose colors alternate from ``env.colors[0]`` at the bottom."""

    def plan(self) -> OracleStep | None:
        env = self.env
        towers = [t for t in env.towers() if relations.tower_is_standing(t)]
        valid = [t for t in towers if env.valid_prefix(t) >= 1]
        if not valid:
            firsts = [b for b in env.blocks() if b.color == env.colors[0]]
            return self.step_clear(firsts[0])
        base = max(valid, key=lambda t: (env.valid_prefix(t), round(float(t[0].xy()[0]), 2)))
        k = env.valid_prefix(base)
        if k < len(base):  # wrong blocks on top of the valid part
            return self.step_clear(base[k - 1])
        need = env.colors[k % 2]
        in_base = {b.id for b in base}
        cands = [b for b in env.blocks() if b.color == need and b.id not in in_base]
        clear = [b for b in cands if env.is_clear(b)]
        if clear:
            return self.step_stack(clear[0], base[-1])
        return self.step_clear(cands[0]) if cands else None


# ------------------------------------------------------------------------------ Matching family
class BowlOracle(BlocksBowlsOracle):
    """Every block into a bowl ``env.good(block, bowl)`` accepts, one block per bowl."""

    def assignment(self) -> dict[str, Any]:
        """Block id -> bowl for the unsatisfied blocks, one block per bowl (exhaustive search)."""
        env = self.env
        blocks = env.blocks()
        settled = {b.id for b in blocks if (w := env.bowl_of(b)) is not None and env.good(b, w)}
        taken = {id(env.bowl_of(b)) for b in blocks if b.id in settled}
        todo = [b for b in blocks if b.id not in settled]
        free = [w for w in env.bowls() if id(w) not in taken]
        for perm in itertools.permutations(free, len(todo)):
            if all(env.good(b, w) for b, w in zip(todo, perm)):
                return {b.id: w for b, w in zip(todo, perm)}
        return {}

    def plan(self) -> OracleStep | None:
        env = self.env
        plan = self.assignment()
        for block in env.blocks():
            if block.id not in plan:
                continue
            bowl = plan[block.id]
            if not env.is_clear(block):
                return self.step_clear(block)
            occ = env.occupant(bowl)
            if occ is not None and occ is not block:
                # the bowl holds a block that belongs elsewhere: move that one first
                target = plan.get(occ.id)
                if target is not None and env.occupant(target) is None:
                    return self.step_into(occ, target)
                return self.step_clear(occ) if not env.is_clear(occ) else self.step_to_region(
                    occ, _free_quadrant(env), phrase="on a free spot of the table"
                )
            return self.step_into(block, bowl)
        return None


def _free_quadrant(env: Any) -> Area:
    counts = {q: sum(1 for o in env.objects if workspace.AREAS[q].contains(*o.xy())) for q in workspace.QUADRANTS}
    return workspace.AREAS[min(counts, key=counts.get)]


class ZoneOracle(BlocksBowlsOracle):
    """Every block whose color has a zone into that zone (onto a block there when it is full)."""

    def plan(self) -> OracleStep | None:
        env = self.env
        pending = [b for b in env.targets() if not relations.in_zone(b, env.zone_of_color(b.color))]
        clear = [b for b in pending if env.is_clear(b)]
        if not clear:
            return self.step_clear(pending[0]) if pending else None
        block = clear[0]
        zone = env.zone_of_color(block.color)
        step = self.step_to_region(block, env.zone_area(zone), phrase=f"in the {zone.color} zone")
        if step is None:
            bases = [b for b in env.blocks() if relations.in_zone(b, zone) and env.is_clear(b)]
            if not bases:
                raise LayoutError("zone is blocked")
            step = self.step_stack(block, bases[0])
            step.subinstruction = step.subinstruction.rsplit(" and place it", 1)[0] + f" and place it in the {zone.color} zone"
        return step


__all__ = [
    "AlternateColorsOracle", "BlocksBowlsOracle", "BowlOracle", "GroupStackOracle", "MoveColorOracle", "MoveOracle",
    "ZoneOracle", "free_regions",
]
