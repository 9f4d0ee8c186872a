"""The oracle of the "same texture / same shape" tasks: wrong objects out of the base, matching ones in.

Matching objects go where the dry-run plan (``oracles/packing.py``, :func:`pack`) put them while
it still holds, else to a flat spot with the open fingers clear of walls and neighbours, else on
a matching pile; grasps must also clear the walls of the bases an object lies outside of.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from shapely import prepared
from shapely.geometry.base import BaseGeometry
from shapely.ops import unary_union

from peria_envs.letters import grasping
from peria_envs.oracles import geometry
from peria_envs.oracles.base import OracleStep
from peria_envs.oracles.geometry import PLACE_GAP, ZONE_MARGIN
from peria_envs.oracles.packing import NO_STACK, Spot, flat_spot, max_layers, pack, stacked_spot
from peria_envs.oracles.vima import VimaOracle
from peria_envs.vima import shapes

if TYPE_CHECKING:
    from peria_envs.scene_objects import SceneObject

#: An object whose bottom is higher than this lies on something (a base floor is lower): the open
#: fingers pass above the table-level neighbours where it lies.
RAISED_Z = 0.02
#: The live oracle keeps a planned spot (``pack``) if its footprint keeps PLACE_GAP less this
#: from the objects already put: they settle a few millimetres off their planned spots.
PLAN_SETTLE = 0.004


class PutSameOracle(VimaOracle):
    """Every matching object into the target base (``env.target_base()``), nothing else in it."""

    def packing(self) -> list[Spot | None]:
        """The dry-run plan of the matching objects in the target base (in its frame, by index)."""
        return pack(self.env.target_base().attrs["shape"], [o.attrs["shape"] for o in self.env.matching()])

    def _pick_ok(self, obj: SceneObject):
        """A predicate on grasps: the open fingers clear the neighbours where ``obj`` lies now,
        and the walls of the bases it lies outside of, where some grasp does.

        Why the walls: the fingers come down to the table, and a base's wall or rim stops the
        outer one (a letter V 5 cm from a container's wall, whose three grasps all close along
        one axis, missed all three in a row, and then none was left to try;
        ``tests/test_env_regressions.py``).
        """
        if obj.z() > RAISED_Z:  # on top of something: the fingers are above the neighbours
            return lambda g: not self.grasp_missed(obj, g)
        usable, off_walls = self._pick_grasps(obj)
        allowed = off_walls or usable
        return lambda g: g in allowed

    def _pick_grasps(self, obj: SceneObject) -> tuple[list, list]:
        """``obj``'s grasps (less those that missed it here) whose open fingers clear the
        neighbours where it lies, and those of them that also clear the walls of the bases it
        lies outside of."""
        ox, oy, oyaw = float(obj.xy()[0]), float(obj.xy()[1]), obj.yaw()
        here, walls = self._obstacle_union((obj,)), self.walls_at(ox, oy)
        here_p = prepared.prep(here) if here is not None else None
        walls_p = prepared.prep(walls) if walls is not None else None

        def clear(g, of) -> bool:
            return of is None or not any(of.intersects(z) for z in grasping.world_zones(g, ox, oy, oyaw, ZONE_MARGIN))

        usable = [g for g in shapes.grasps(obj.attrs["shape"]) if not self.grasp_missed(obj, g) and clear(g, here_p)]
        return usable, [g for g in usable if clear(g, walls_p)]

    def walls_at(self, x: float, y: float):
        """The footprints of the bases that (x, y) is not inside (None if none): a finger coming
        down there must miss them (see ``_pick_ok``)."""
        walls = [self.env.footprint(b) for b in self.env.bases()
                 if not shapes.contains(b.attrs["shape"], tuple(float(v) for v in b.xy()), b.yaw(), (x, y))]
        return unary_union(walls) if walls else None

    def grasp_for(self, obj: SceneObject, x: float, y: float, yaw: float, exclude: tuple[SceneObject, ...] = ()):
        """``VimaOracle.grasp_for`` with the base walls as obstacles: the fingers clear the bases
        at the pick (unless ``obj`` lies inside one) and at (x, y) (unless that is inside one).
        A raised object's pick side is free (``RAISED_Z``).

        Why: this chooses the free spots of ``step_away`` (and the recovery benchmark's
        perturbations), and a spot beside a wall where no grasp's fingers miss it cannot be left
        again (see ``_pick_ok``).
        """
        ox, oy = (float(v) for v in obj.xy())
        here = None if obj.z() > RAISED_Z else self._obstacle_union((obj, *exclude))
        there = self._obstacle_union((obj, *exclude))
        pick_walls, place_walls = self.walls_at(ox, oy), self.walls_at(x, y)
        if obj.z() <= RAISED_Z and pick_walls is not None:
            here = pick_walls if here is None else here.union(pick_walls)
        if place_walls is not None:
            there = place_walls if there is None else there.union(place_walls)
        fits = [
            g for g in self.grasps_of(obj)
            if (here is None or not any(z.intersects(here) for z in grasping.world_zones(g, ox, oy, obj.yaw(), ZONE_MARGIN)))
            and (there is None or not any(z.intersects(there) for z in grasping.world_zones(g, x, y, yaw, ZONE_MARGIN)))
        ]
        return self.prefer_hand_clear(fits, obj, x, y, yaw, exclude)

    def graspable(self, obj: SceneObject) -> bool:
        """Whether some grasp of ``obj`` clears its neighbours and the base walls where it lies."""
        return bool(self._pick_grasps(obj)[1])

    def spot_in(self, obj: SceneObject, base: SceneObject) -> Spot | None:
        """Where the oracle puts ``obj`` in ``base`` now: flat if it fits, else on a matching pile."""
        bx, by = (float(v) for v in base.xy())
        pose = (bx, by, base.yaw())
        occupied = [self.env.footprint(o) for o in self.env.dragged() if o is not obj]
        pick_ok = self._pick_ok(obj)
        # as VimaOracle.prefer_hand_clear: across a long carry an object can pivot between the pads,
        # in a bowl then landing on the sloped wall (an L-shape did)
        prefer = self.closes_across_carry(obj, bx, by)
        # spots with the hand's body clear of tall neighbours at both ends first (VimaOracle.hand_clear:
        # a hand coming down beside a 2-high pile sweeps its top object out)
        spot = self.planned_spot(obj, base, pick_ok, prefer)
        if spot is not None:
            return spot
        spot = flat_spot(obj.attrs["shape"], base.attrs["shape"], pose, occupied, pick_ok, prefer,
                         lambda g, x, y, yaw: self.hand_clear(g, obj, x, y, yaw))
        if spot is not None or max_layers(base.attrs["shape"]) < 2 or obj.attrs["shape"] in NO_STACK:
            return spot
        want = {o.id for o in self.env.matching()}
        tops = [
            o for o in self.env.dragged()
            if o is not obj and o.id in want and self.env.inside(o, base) and not self.env.above(o)
            and self.env.layer(o, base) < max_layers(base.attrs["shape"]) and o.attrs["shape"] not in NO_STACK
        ]
        tops.sort(key=lambda o: (self.env.layer(o, base), o.attrs["index"]))
        for sup in tops:
            spot = stacked_spot(obj.attrs["shape"], base.attrs["shape"], pose, sup.xy(), sup.yaw(), pick_ok, prefer,
                                lambda g, x, y, yaw, sup=sup: self.hand_clear(g, obj, x, y, yaw, (sup,)),
                                self._beside(obj, sup, base))
            if spot is not None:
                return spot
        return None

    def _beside(self, obj: SceneObject, sup: SceneObject, base: SceneObject) -> list[BaseGeometry]:
        """Footprints of the objects in ``base`` beside ``sup``'s pile (not ``obj``)."""
        pile = self.env.footprint(sup)
        return [fp for o in self.env.dragged() if o is not obj and o is not sup
                and self.env.inside(o, base) and not (fp := self.env.footprint(o)).intersects(pile)]

    def planned_spot(self, obj: SceneObject, base: SceneObject, pick_ok=None, prefer=None) -> Spot | None:
        """``obj``'s spot in the dry-run plan (:func:`pack`), if it still fits where things lie now.

        Why: the greedy scan is on a knife's edge (a neighbour 1 mm and 2 degrees off its planned
        spot can send the next object to another spot, after which the last one fits nowhere:
        ``test_vima_same.py::test_the_oracle_follows_the_dry_run_plan``); following the plan
        keeps the sampler's promise that every matching object has a place.  None when the plan
        no longer holds (an off-plan state): the caller then searches.
        """
        match = self.env.matching()
        plan = self.packing()
        k = next((i for i, o in enumerate(match) if o is obj), None)
        sp = plan[k] if k is not None and k < len(plan) else None
        if sp is None:
            return None
        bx, by = (float(v) for v in base.xy())
        pose = (bx, by, base.yaw())
        shape, base_shape = obj.attrs["shape"], base.attrs["shape"]
        if sp.support is None:
            occupied = [self.env.footprint(o) for o in self.env.dragged() if o is not obj]
            return flat_spot(shape, base_shape, pose, occupied, pick_ok, prefer,
                             lambda g, x, y, yaw: self.hand_clear(g, obj, x, y, yaw),
                             at=(sp.x, sp.y, sp.yaw), gap=PLACE_GAP - PLAN_SETTLE)
        root = match[sp.support]
        if not self.env.inside(root, base) or self.env.layer(root, base) != 1:
            return None
        top = root
        while (above := self.env.above(top)):
            top = above[0]
        if top is obj or self.env.layer(top, base) >= max_layers(base_shape) or top.attrs["shape"] in NO_STACK:
            return None
        if float(np.linalg.norm(top.xy() - root.xy())) > shapes.THICKNESS:
            return None  # the pile leans: do not build on it
        return stacked_spot(shape, base_shape, pose, top.xy(), top.yaw(), pick_ok, prefer,
                            lambda g, x, y, yaw: self.hand_clear(g, obj, x, y, yaw, (top,)),
                            self._beside(obj, top, base))

    def plan(self) -> OracleStep | None:
        base = self.env.target_base()
        want = {o.id for o in self.env.matching()}
        # 1. wrong objects out of the target base (whatever lies on them first)
        for o in self.env.dragged():
            if o.id not in want and self.env.inside(o, base):
                top = o
                while (above := self.env.above(top)):
                    top = above[0]
                step = self.step_away(top)
                if step is not None:
                    return step
        # 2. the missing matching objects in
        missing = [o for o in self.env.matching() if not self.env.inside(o, base)]
        for o in missing:
            if self.env.above(o):
                step = self.step_away(self.env.above(o)[0])
                if step is not None:
                    return step
                continue
            spot = self.spot_in(o, base)
            if spot is None:
                continue
            step = self._move_with(o, spot, f"into {self.env.name_of(base)}", base.id)
            if step is not None:
                return step
        # 3. no spot: neighbours block the fingers at the pick; move one of the grasp with the
        #    fewest blockers away (a distractor first)
        for o in missing:
            blocker = self._blocker(o)
            if blocker is not None and not self.env.inside(blocker, base):
                step = self.step_away(blocker)
                if step is not None:
                    return step
        return None

    def _blocker(self, obj: SceneObject) -> SceneObject | None:
        """A neighbour in the way of ``obj``'s open fingers, for the grasp with the fewest of them."""
        want = {o.id for o in self.env.matching()}
        others = [o for o in self.env.dragged() if o is not obj]
        ox, oy = (float(v) for v in obj.xy())
        best: list[SceneObject] | None = None
        for g in shapes.grasps(obj.attrs["shape"]):
            zones = grasping.world_zones(g, ox, oy, obj.yaw(), ZONE_MARGIN)
            hit = [o for o in others if any(z.intersects(self.env.footprint(o)) for z in zones)]
            if hit and (best is None or len(hit) < len(best)):
                best = hit
        if not best:
            return None
        best.sort(key=lambda o: (o.id in want, o.attrs["index"]))
        return best[0]

    def _move_with(self, obj: SceneObject, spot: Spot, phrase: str, target: str) -> OracleStep | None:
        ox, oy = (float(v) for v in obj.xy())
        px, py, pyaw = grasping.tcp_pose(spot.grasp, ox, oy, obj.yaw())
        qx, qy, qyaw = grasping.tcp_pose(spot.grasp, spot.x, spot.y, spot.yaw)
        action = geometry.pick_place_action((px, py), geometry.wrap_angle(pyaw), (qx, qy), geometry.wrap_angle(qyaw))
        return OracleStep(action, f"put {self.env.name_of(obj)} {phrase}", obj.id, target)


__all__ = ["PLAN_SETTLE", "PutSameOracle", "RAISED_Z"]
