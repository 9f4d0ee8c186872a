"""The VIMA oracle's steps: grasps that clear the neighbours and the hand, free poses, moves.

Every VIMA pick-and-place planner (``oracles/vima_goals.py``, ``oracles/vima_same.py``) builds on
:class:`VimaOracle`.  Grasps are the shapes' (``vima/shapes.py``); finger zones and TCP poses are
``letters/grasping.py``'s; a grasp that missed an object where it lies now (``env.missed_grasps``,
recorded by the env) is not tried again.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from shapely import affinity, prepared
from shapely.geometry import Point, box
from shapely.ops import unary_union

from peria_envs import workspace
from peria_envs.executors.panda import GRASP_DEPTH, MIN_TCP_Z
from peria_envs.letters import grasping
from peria_envs.oracles import geometry
from peria_envs.oracles.base import Oracle, OracleStep
from peria_envs.oracles.geometry import PLACE_GAP, ZONE_MARGIN
from peria_envs.vima import shapes
from peria_envs.workspace import Area

if TYPE_CHECKING:
    from peria_envs.scene_objects import SceneObject

#: A recorded missed grasp is avoided while its object stays this close to where it missed (a
#: miss often nudges the object by about a centimetre).
MISS_RADIUS = 0.02
MISS_ANGLE = 0.3
#: The Panda hand's body around the TCP, measured from its collision meshes: +-HAND_HALF[0]
#: across the closing axis, +-HAND_HALF[1] along it, from HAND_BOTTOM above the TCP up.
HAND_HALF = (0.032, 0.104)
HAND_BOTTOM = 0.037
#: Room kept between the hand's body and a tall neighbour (horizontal and vertical).
HAND_MARGIN = 0.008
#: Carries longer than this prefer a grasp closing within asin(CARRY_ALIGN_SIN) of the carry direction.
CARRY_ALIGN_MIN = 0.1
CARRY_ALIGN_SIN = math.sin(math.radians(45))


def across_carry(g, obj_yaw: float, direction: np.ndarray) -> float:
    """|sin| of the angle between grasp ``g``'s closing axis (object at ``obj_yaw``) and ``direction``."""
    a = obj_yaw + g.yaw
    axis = np.array([-math.sin(a), math.cos(a)])
    return abs(float(axis[0] * direction[1] - axis[1] * direction[0]))


class VimaOracle(Oracle):
    """Moves of VIMA objects on the env's objects (``env.objects``, ``env.footprint(o)``)."""

    def _obstacle_union(self, exclude: tuple[SceneObject, ...] = ()):
        ids = {o.id for o in exclude}
        polys = [self.env.footprint(o) for o in self.env.objects if o.id not in ids and o.kind == "object"]
        return unary_union(polys) if polys else None

    def grasps_of(self, obj: SceneObject) -> list:
        """``obj``'s grasps, best first, without those that already missed it where it lies now.

        Why: a grasp can fail at one pose of the workspace and not at another (measured: three of a
        pentagon's six grasps close on nothing at x = -0.28 m); an oracle that solves from any state
        must not retry the same miss until the step limit.
        """
        return [g for g in shapes.grasps(obj.attrs["shape"]) if not self.grasp_missed(obj, g)]

    def grasp_missed(self, obj: SceneObject, grasp) -> bool:
        (x, y), yaw = obj.xy(), obj.yaw()
        return any(
            oid == obj.id and g == grasp and math.hypot(x - mx, y - my) < MISS_RADIUS
            and abs(geometry.wrap_angle(yaw - myaw)) < MISS_ANGLE
            for oid, g, mx, my, myaw in getattr(self.env, "missed_grasps", ())
        )

    def grasp_for(self, obj: SceneObject, x: float, y: float, yaw: float, exclude: tuple[SceneObject, ...] = ()):
        """A grasp of ``obj`` whose fingers clear the neighbours both where it lies and at (x, y, yaw)."""
        here = self._obstacle_union((obj, *exclude))
        ox, oy = obj.xy()
        fits = []
        for g in self.grasps_of(obj):
            zones = grasping.world_zones(g, ox, oy, obj.yaw(), ZONE_MARGIN) + grasping.world_zones(g, x, y, yaw, ZONE_MARGIN)
            if here is None or not any(z.intersects(here) for z in zones):
                fits.append(g)
        return self.prefer_hand_clear(fits, obj, x, y, yaw, exclude)

    def prefer_hand_clear(self, grasps: list, obj: SceneObject, x: float, y: float, yaw: float,
                          exclude: tuple[SceneObject, ...] = ()):
        """The first of ``grasps`` whose hand body clears tall neighbours (else the first; None if empty).

        Why: the finger-zone tests see only the fingertips; the hand above them is 21 cm long along
        the closing axis and comes down to 3.7 cm above the TCP, so next to a stack of two or more
        it lands on the stack: a 3-high stack 11 cm from the pick along the closing axis stops the
        descent, which reads it as contact, and the fingers close on air
        (``tests/test_vima_grasps.py::test_hand_clear_sees_a_tall_stack_under_the_hand``).
        """
        clear = [g for g in grasps if self.hand_clear(g, obj, x, y, yaw, exclude)] or grasps[:1]
        if not clear:
            return None
        across = self.closes_across_carry(obj, x, y)
        return min(clear, key=across) if across is not None else clear[0]

    @staticmethod
    def closes_across_carry(obj: SceneObject, x: float, y: float):
        """A predicate on grasps, True for those closing more than 45 degrees off the carry of
        ``obj`` to (x, y); None for carries under ``CARRY_ALIGN_MIN`` (any grasp will do).

        Why: a parallel gripper holds against the carry's inertia with its grip along the closing
        axis but only by friction across it, where an object can pivot between the pads and land
        askew (a block carried 26 cm across its closing axis landed tilted beside its target;
        ``tests/test_env_regressions.py``).
        """
        carry = np.array([x, y], dtype=np.float64) - obj.xy()
        dist = float(np.linalg.norm(carry))
        if dist < CARRY_ALIGN_MIN:
            return None
        d = carry / dist
        return lambda g: across_carry(g, obj.yaw(), d) > CARRY_ALIGN_SIN

    def hand_clear(self, g, obj: SceneObject, x: float, y: float, yaw: float,
                   exclude: tuple[SceneObject, ...] = ()) -> bool:
        """Whether the hand's body misses every other object at the pick and at the place (x, y, yaw).

        At the pick every other object counts; at the place the objects of ``exclude`` (what
        ``obj`` goes onto) do not, and the TCP is as high above their top as it was above the table.
        """
        h = float(shapes.object_extent(obj.attrs["shape"])[2])
        grip = max(float(obj.z()) + h - GRASP_DEPTH, MIN_TCP_Z) - float(obj.z())  # TCP above obj's bottom
        ids = {o.id for o in exclude}
        below = [float(o.z()) + float(shapes.object_extent(o.attrs["shape"])[2]) for o in exclude
                 if self.env.footprint(o).buffer(0.01).contains(Point(float(x), float(y)))]
        ox, oy = obj.xy()
        for (px, py, pyaw, bottom), skip in (
            ((float(ox), float(oy), obj.yaw(), float(obj.z())), set()),
            ((x, y, yaw, max(below, default=0.0)), ids),
        ):
            hand = self.hand_zone(g, px, py, pyaw)
            floor = bottom + grip + HAND_BOTTOM - HAND_MARGIN  # the hand's underside, less the margin
            for o in self.env.objects:
                if o is obj or o.id in skip:
                    continue
                top = float(o.z()) + float(shapes.object_extent(o.attrs["shape"])[2])
                if top > floor and hand.intersects(self.env.footprint(o)):
                    return False
        return True

    @staticmethod
    def hand_zone(g, x: float, y: float, yaw: float):
        """The hand body's footprint (plus HAND_MARGIN) for grasp ``g`` of an object at (x, y, yaw)."""
        tx, ty, tyaw = grasping.tcp_pose(g, x, y, yaw)
        hx, hy = HAND_HALF[0] + HAND_MARGIN, HAND_HALF[1] + HAND_MARGIN
        return affinity.translate(affinity.rotate(box(-hx, -hy, hx, hy), tyaw, origin=(0, 0), use_radians=True), tx, ty)

    def step_move(
        self, obj: SceneObject, x: float, y: float, yaw: float, phrase: str, target: str,
        exclude: tuple[SceneObject, ...] = (),
    ) -> OracleStep | None:
        """Pick ``obj`` and put it down at (x, y, yaw); None when no grasp fits."""

        g = self.grasp_for(obj, x, y, yaw, exclude)
        if g is None:
            return None
        ox, oy = obj.xy()
        px, py, pyaw = grasping.tcp_pose(g, ox, oy, obj.yaw())
        qx, qy, qyaw = grasping.tcp_pose(g, x, y, yaw)
        action = geometry.pick_place_action((px, py), geometry.wrap_angle(pyaw), (qx, qy), geometry.wrap_angle(qyaw))
        return OracleStep(action, f"{self.move_verb(obj)} {self.env.describe(obj)} {phrase}", obj.id, target)

    @staticmethod
    def move_verb(obj: SceneObject) -> str:
        return "put"

    def free_pose_for(
        self, obj: SceneObject, region: Area = workspace.WORKSPACE, keep_out: list[Any] = (), yaw: float | None = None,
    ) -> tuple[float, float, float] | None:
        """A deterministic free pose for ``obj`` in ``region`` (scanned from the robot side)."""
        yaw = obj.yaw() if yaw is None else yaw
        fp0 = shapes.footprint(obj.attrs["shape"], 0.0, 0.0, yaw)
        bx0, by0, bx1, by1 = fp0.bounds
        lo_x, hi_x = max(region.x_min, workspace.X_MIN) - bx0 + 0.005, min(region.x_max, workspace.X_MAX) - bx1 - 0.005
        lo_y, hi_y = max(region.y_min, workspace.Y_MIN) - by0 + 0.005, min(region.y_max, workspace.Y_MAX) - by1 - 0.005
        others = [self.env.footprint(o) for o in self.env.objects if o is not obj]
        near = prepared.prep(unary_union(others).buffer(PLACE_GAP)) if others else None
        keep = prepared.prep(unary_union(list(keep_out))) if keep_out else None
        for x in np.arange(lo_x, hi_x + 1e-9, 0.01):
            for y in np.arange(hi_y, lo_y - 1e-9, -0.01):
                fp = affinity.translate(fp0, float(x), float(y))
                if near is not None and near.intersects(fp):
                    continue
                if keep is not None and keep.intersects(fp):
                    continue
                if self.grasp_for(obj, float(x), float(y), yaw) is None:
                    continue
                return float(x), float(y), yaw
        return None

    def step_away(self, obj: SceneObject, keep_out: list[Any] = ()) -> OracleStep | None:
        """Move ``obj`` to free table space outside ``keep_out`` (e.g. off a goal it blocks)."""
        for name in (*workspace.QUADRANTS, None):
            region = workspace.AREAS[name] if name else workspace.WORKSPACE
            spot = self.free_pose_for(obj, region, keep_out)
            if spot is not None:
                area = workspace.quadrant_containing(spot[0], spot[1]) or "table"
                return self.step_move(obj, *spot, f"to a free spot in the {area}", area)
        return None


__all__ = ["VimaOracle", "across_carry"]
