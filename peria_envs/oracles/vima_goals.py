"""The oracles of the VIMA tasks with goal poses: rearrange (then restore), follow motion, stack in order.

:class:`StrictVimaOracle` brings objects to goal positions from any state (``plan_to_goals``):
each to its goal at the yaw needing the least wrist turn, blockers of a goal or of a grasp moved
out of the way first.  It stops once the env has marked the episode failed (``env.failed``).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from shapely.ops import unary_union

from peria_envs import workspace
from peria_envs.letters import grasping
from peria_envs.oracles.base import OracleStep
from peria_envs.oracles.geometry import PLACE_GAP, ZONE_MARGIN
from peria_envs.oracles.vima import VimaOracle
from peria_envs.vima import shapes

if TYPE_CHECKING:
    from peria_envs.scene_objects import SceneObject

Pose2 = tuple[float, float, float]
#: Yaws tried at a goal position, after the goal yaw (up to symmetry): the least wrist turn first.
YAW_TRIES = (0.0, math.pi / 2, -math.pi / 2, math.pi / 4, -math.pi / 4, 3 * math.pi / 4, -3 * math.pi / 4, math.pi)
#: At the pick, the open fingers keep this far from the stack's footprint (besides ZONE_MARGIN).
STACK_FINGER_GAP = 0.012


def equivalent_yaw(goal: float, current: float, symmetry: float) -> float:
    """The yaw that looks like ``goal`` (rotational symmetry ``symmetry``) nearest ``current``."""
    if symmetry <= 1e-9:
        return current  # round: every yaw looks the same
    k = round((current - goal) / symmetry)
    return float(math.remainder(goal + k * symmetry, 2 * math.pi))


class StrictVimaOracle(VimaOracle):
    """Goal poses from any state; nothing to do once the episode has failed."""

    def next_step(self) -> OracleStep | None:
        if self.env.judge():
            return None
        return super().next_step()

    def blockers(self, obj: SceneObject, fp) -> list[SceneObject]:
        """Other objects whose footprints come within PLACE_GAP of ``fp``."""
        zone = fp.buffer(PLACE_GAP)
        return [o for o in self.env.objects if o is not obj and o.z() < 0.02 and self.env.footprint(o).intersects(zone)]

    def pose_options(self, obj: SceneObject, pose: Pose2) -> list[Pose2]:
        """Free poses at ``pose``'s position, the least wrist turn first.

        Goals match by position only; the goal yaw (up to the shape's symmetry, so the object
        looks as in the prompt) comes first, then other yaws in 45 degree steps.  Why the least
        turn: a large wrist turn may hit a joint limit and flip the carried object by a half
        turn about the grasp point, moving its centre by twice the grasp offset.
        """
        base = equivalent_yaw(pose[2], obj.yaw(), self.symmetry_of(obj))
        out = []
        for dyaw in YAW_TRIES:
            yaw = float(math.remainder(base + dyaw, 2 * math.pi))
            if not self.blockers(obj, self.env.goal_footprint(obj, (pose[0], pose[1], yaw))):
                out.append((pose[0], pose[1], yaw))
        return out

    def step_to_pose(self, obj: SceneObject, pose: Pose2, phrase: str, target: str,
                     spare: tuple[SceneObject, ...] = ()) -> OracleStep | None:
        """Put ``obj`` at ``pose``'s position (any free yaw, see :meth:`pose_options`).

        With ``spare``, placements that would leave one of those objects without a usable grasp
        are refused (a one-step lookahead: putting an object back next to one still to be moved
        can box the latter in); :meth:`plan_to_goals` asks again without ``spare`` when every
        pending object is refused.
        """
        for x, y, yaw in self.pose_options(obj, pose):
            step = self.step_move(obj, x, y, yaw, phrase, target)
            if step is None:
                continue
            if not any(self._boxed_in(p, obj, (x, y, yaw)) for p in spare if p is not obj):
                return step
        return None

    def _boxed_in(self, other: SceneObject, moved: SceneObject, pose: Pose2) -> bool:
        """Whether ``other`` has no grasp whose fingers clear everything once ``moved`` is at ``pose``."""
        polys = [self.env.footprint(o) for o in self.env.objects if o is not other and o is not moved and o.kind == "object"]
        polys.append(self.env.goal_footprint(moved, pose))
        ox, oy = other.xy()
        for g in shapes.grasps(other.attrs["shape"]):
            zones = grasping.world_zones(g, ox, oy, other.yaw(), ZONE_MARGIN)
            if not any(z.intersects(p) for z in zones for p in polys):
                return False
        return True

    def grasp_zones(self, obj: SceneObject) -> list[Any]:
        """The finger zones of ``obj``'s two best grasps where it lies (table frame)."""
        ox, oy = obj.xy()
        return [z for g in self.grasps_of(obj)[:2] for z in grasping.world_zones(g, ox, oy, obj.yaw(), ZONE_MARGIN)]

    def grasp_blockers(self, obj: SceneObject) -> list[SceneObject]:
        """Neighbours in the finger zones of ``obj``'s best grasps where it lies."""
        zones = self.grasp_zones(obj)
        return [o for o in self.env.objects if o is not obj and any(z.intersects(self.env.footprint(o)) for z in zones)]

    @staticmethod
    def symmetry_of(obj: SceneObject) -> float:
        return float(shapes.spec(obj.attrs["shape"]).symmetry)

    def plan_to_goals(self, goals: dict[str, Pose2], goalless: list[SceneObject],
                      phrase: str = "to its goal") -> OracleStep | None:
        """Oracle from any state: bring every object with a goal there; clear goals of blockers.

        ``goalless`` objects (distractors) must end off every goal: one sitting on a goal is moved
        to free space outside all goals.
        """
        by_id = {o.id: o for o in self.env.objects}
        pending = [by_id[i] for i, p in goals.items() if not self.env.near(by_id[i], p)]
        goal_fps = [self.env.goal_footprint(by_id[i], p).buffer(PLACE_GAP) for i, p in goals.items()]
        for spare in (tuple(pending), ()):
            for o in pending:
                words = f"{phrase} in the {workspace.quadrant_of(*goals[o.id][:2])}"
                step = self.step_to_pose(o, goals[o.id], words, o.id, spare=spare)
                if step is not None:
                    return step
        pending_ids = {p.id for p in pending}
        # every pending goal is blocked: move the blocker of the first one out of the way
        for o in pending:
            for b in self.blockers(o, self.env.goal_footprint(o, goals[o.id])):
                if b.id in goals and b.id not in pending_ids:
                    continue  # a finished object is never moved away from its own goal
                step = self.step_away(b, keep_out=goal_fps)
                if step is not None:
                    return step
        # or a pending object cannot be grasped: move a neighbour out of its finger zones, to a
        # spot outside every pending object's finger zones too (else the next plan moves it
        # again by a centimetre, for ever: measured from an off-plan state)
        zones = [z for o in pending for z in self.grasp_zones(o)]
        for o in pending:
            for b in self.grasp_blockers(o):
                step = self.step_away(b, keep_out=goal_fps + zones) or self.step_away(b, keep_out=goal_fps)
                if step is not None:
                    return step
        for d in goalless:
            if any(self.env.near(d, p) for p in goals.values()):
                step = self.step_away(d, keep_out=goal_fps)
                if step is not None:
                    return step
        return None


class RearrangeOracle(StrictVimaOracle):
    """Every target to its goal, distractors off every goal."""

    def plan(self) -> OracleStep | None:
        return self.plan_to_goals(self.env.goals, self.env.distractor_objects())


class RestoreOracle(RearrangeOracle):
    """The goal setup first, then every object back where it started."""

    def plan(self) -> OracleStep | None:
        if not self.env.goal_reached:
            if self.env.goal_setup_reached()[0]:
                # the goal setup holds (e.g. checked before a step was judged): restore next
                return self.plan_to_goals(self.env.starts, [], phrase="back to where it started")
            return self.plan_to_goals(self.env.goals, self.env.distractor_objects())
        return self.plan_to_goals(self.env.starts, [], phrase="back to where it started")


class FollowMotionOracle(StrictVimaOracle):
    """The target to the next frame's position."""

    def plan(self) -> OracleStep | None:
        if self.env.reached >= len(self.env.frames):
            return None
        pose = self.env.frames[self.env.reached]
        return self.step_to_pose(self.env.target, pose, f"to {workspace.grid_words(pose[0], pose[1])} of the table", f"frame_{self.env.reached + 1}")


class StackFollowOracle(StrictVimaOracle):
    """The next mover onto the top of the stack, fingers clear of the stack at the pick."""

    def grasp_for(self, obj: SceneObject, x: float, y: float, yaw: float, exclude: tuple[SceneObject, ...] = ()):
        """A grasp whose fingers clear the stack at the pick by :data:`STACK_FINGER_GAP`.

        Why: the stack (``exclude``) is what the mover goes onto, so it is no obstacle where the
        mover is put down, but where the mover is picked up the stack is a tall neighbour, and a
        finger's body is wider than the pad zone the footprint test uses.  Ignoring it there let
        an open finger come down on a 3-high stack 9 cm from the pick, which knocked the stack
        askew, and the grasp missed (``tests/test_env_regressions.py``).  Falls back to the looser
        check when no grasp clears.
        """
        if exclude:
            stack = unary_union([self.env.footprint(o) for o in exclude]).buffer(STACK_FINGER_GAP)
            ox, oy = obj.xy()
            fits = [
                g for g in self.grasps_of(obj)
                if not any(z.intersects(stack) for z in grasping.world_zones(g, ox, oy, obj.yaw(), ZONE_MARGIN))
                and self._grasp_clears_others(g, obj, x, y, yaw, exclude)
            ]
            if fits:
                return self.prefer_hand_clear(fits, obj, x, y, yaw, exclude)
        return super().grasp_for(obj, x, y, yaw, exclude)

    def _grasp_clears_others(self, g, obj: SceneObject, x: float, y: float, yaw: float, exclude: tuple[SceneObject, ...]) -> bool:
        """The base class's test for one grasp: finger zones at pick and place clear the non-stack objects."""
        here = self._obstacle_union((obj, *exclude))
        if here is None:
            return True
        ox, oy = obj.xy()
        zones = grasping.world_zones(g, ox, oy, obj.yaw(), ZONE_MARGIN) + grasping.world_zones(g, x, y, yaw, ZONE_MARGIN)
        return not any(z.intersects(here) for z in zones)

    def plan(self) -> OracleStep | None:
        if self.env.stacked >= len(self.env.movers):
            return None
        chain = [self.env.bottom, *self.env.movers[: self.env.stacked]]
        top, obj = chain[-1], self.env.movers[self.env.stacked]
        tx, ty = (float(v) for v in top.xy())
        return self.step_move(obj, tx, ty, obj.yaw(), f"on {self.env.describe(top)}", top.id, exclude=tuple(chain))


__all__ = [
    "FollowMotionOracle", "Pose2", "RearrangeOracle", "RestoreOracle", "STACK_FINGER_GAP", "StackFollowOracle",
    "StrictVimaOracle", "equivalent_yaw",
]
