"""VIMA-BENCH one-shot imitation: FollowMotionObj and StackObjFollow (strict order).

VIMA-Bench's ``follow_motion`` / ``follow_order`` (``one_shot_imitation/``): the prompt shows a
sequence of scene frames, and every primitive must reproduce the *next* frame; "NO mistakes are
allowed": a step whose result matches no (next) frame fails the episode at once.  Matching is by
position only, as in VIMA.

- FollowMotionObj: one object visits ``n`` (2-8) positions drawn as a random walk over
  :data:`MOTION_POINTS` points on an ellipse around the workspace centre (VIMA: points on a
  circle); consecutive positions are at least :data:`MIN_HOP` apart, so one position never
  matches two consecutive frames.  Tolerance :data:`~peria_envs.tasks.vima.rearrange.POS_EPS`.
- StackObjFollow: 2-8 "movers" are stacked one by one, in the shown order, on a bottom object
  that stays where it is; one distractor stays out.  Frames show the stack after each step.
  Stacked objects are the convex flat shapes of :data:`STACK_SHAPES` (3 cm slabs: a letter, a
  star, a flower or a cross tips over on another slab's edge or into its notch; see
  ``docs/tasks.md``).  "On" means the
  centre within :data:`STACK_XY_TOL` of the one below and resting one slab thickness higher.
  A stack grows to 27 cm; the movers picked once it is 4 slabs high start
  :data:`TALL_CLEARANCE` from it, because the arm's wrist, not only the hand, passes beside a
  tall stack when it comes down to a pick next to it.

Both tasks fail (``info["fail"]``) on a step that does not reproduce the next frame and on VIMA's
workspace rule (:class:`~peria_envs.tasks.vima.rearrange.StrictVimaEnv`).
"""

from __future__ import annotations

import math

import numpy as np
from shapely.geometry import Point

from peria_envs import workspace
from peria_envs.oracles import vima_goals as oracle
from peria_envs.oracles.geometry import area_box
from peria_envs.registration import peria_env
from peria_envs.scene_objects import SceneObject
from peria_envs.tasks.common import LayoutError, sample_count
from peria_envs.tasks.vima.base import VimaObjectSpec
from peria_envs.tasks.vima.rearrange import POS_EPS, Pose2, StrictVimaEnv
from peria_envs.vima import shapes

#: Candidate positions of FollowMotionObj: points on an ellipse around the workspace centre.
MOTION_POINTS = 8
MOTION_RADII = (0.12, 0.18)  # along x (depth) and y (width), metres
#: Consecutive positions of the walk are at least this far apart (> 2 POS_EPS).
MIN_HOP = 2.2 * POS_EPS
#: Shapes that stack stably as 3 cm slabs (every level keeps those of its shape set).  Not the
#: flower nor the cross: their notched outlines leave a pentagon or flower put on them resting on
#: two lobes/arms only, and it tipped into a notch on the last step (L1 oracle 48/50).
STACK_SHAPES = ("block", "pentagon", "hexagon", "round")
#: Stacking tolerances: centre offset to the object below, and height error of a level.
STACK_XY_TOL = 0.03
STACK_Z_TOL = 0.012
#: Movers from the TALL_FROM-th on (the stack is then TALL_FROM slabs high when they are picked)
#: start with their footprint TALL_CLEARANCE from the bottom object's centre.  Why: coming down
#: to a pick 9-15 cm from a 7-8 slab stack, the wrist (which stands 9 cm off the hand's axis)
#: knocked its top off, or the forearm reached over it and the descent stopped on it (measured
#: with and without the keep-out by ``benchmarks/tall_stacks.py``, see ``docs/tasks.md``).
TALL_FROM = 4
TALL_CLEARANCE = 0.2


def _frames_slot(n: int) -> str:
    """The ``{frames}`` slot of the templates: one image placeholder per frame, in order."""
    return " ".join(f"{{frame_{i + 1}}}" for i in range(n))


@peria_env("FollowMotionObj")
class FollowMotionObj(StrictVimaEnv):
    """Move one object through the positions shown in n frames, in order, with no mistake.

    **Task Description:**
    "Follow this motion for {object}: {frames}." (VIMA-Bench ``follow_motion``): ``{object}`` shows
    the object alone, frame i the scene with the object at position i of the motion; each step must
    put the object at the next frame's position.  Horizon: the frames (2-8).

    **Randomizations:**
    - one object: a dragged shape and a dragged texture of the level; its yaw, uniform in
      [-pi, pi], is kept in every frame
    - n = 2-8 frames; ``MOTION_POINTS`` (8) points on an ellipse of radii ``MOTION_RADII`` (12 cm in
      x, 18 cm in y) around the workspace centre, at a random phase, those where the object fits in
      the workspace; a random walk of n + 1 of them, consecutive ones at least ``MIN_HOP`` (11 cm)
      apart; the object starts at the first, frame i shows it at point i + 1
    - shapes, textures and levels: :class:`~peria_envs.tasks.vima.base.VimaEnv`

    **Success Conditions:**
    - after each step the object's centre is within ``POS_EPS`` (5 cm) of the next frame's
      position, through the last frame
    - fails (``info["fail"]``) on a step that matches no frame or another frame, when the object
      leaves ``workspace.REACH`` or falls off the table
    - progress: the frames reached / n
    """

    TEMPLATE = "Follow this motion for {object}: {frames}."
    VIMA_NAMES = {"object": "dragged_obj"}  # and {frame_1}... -> {frame_0}...
    HORIZON = (2, 8)
    FAMILY = "follow"
    ORACLE = oracle.FollowMotionOracle

    def _sample_objects(self, rng: np.random.Generator) -> list[VimaObjectSpec]:
        return self.sample_specs(rng, 1, role="dragged")

    def _motion_points(self, rng: np.random.Generator, shape: str, yaw: float) -> list[tuple[float, float]]:
        cx, cy = workspace.CENTER
        phase = float(rng.uniform(0, 2 * math.pi))
        ws = area_box(workspace.WORKSPACE)
        pts = []
        for k in range(MOTION_POINTS):
            a = phase + 2 * math.pi * k / MOTION_POINTS
            x, y = cx + MOTION_RADII[0] * math.cos(a), cy + MOTION_RADII[1] * math.sin(a)
            if ws.contains(shapes.footprint(shape, x, y, yaw)):
                pts.append((x, y))
        if len(pts) < 3:  # pragma: no cover - the ellipse lies well inside the workspace
            raise LayoutError("motion points do not fit")
        return pts

    def _sample(self, rng: np.random.Generator) -> None:
        n = sample_count(rng, *self.HORIZON)
        shape = self.object_specs[0].shape
        yaw = float(rng.uniform(-math.pi, math.pi))
        pts = self._motion_points(rng, shape, yaw)
        walk = [pts[int(rng.integers(len(pts)))]]
        for _ in range(n):
            far = [p for p in pts if math.dist(p, walk[-1]) >= MIN_HOP]
            walk.append(far[int(rng.integers(len(far)))])
        obj = self.put(0, walk[1][0], walk[1][1], yaw)
        self.prompt_assets["object"] = self.object_asset(obj)
        for i, (x, y) in enumerate(walk[1:]):  # frame i: the scene after step i
            self.set_pose_now(obj, x, y, yaw)
            self.prompt_assets[f"frame_{i + 1}"] = self.scene_asset()
        self.set_pose_now(obj, walk[0][0], walk[0][1], yaw)
        self.frames: list[Pose2] = [(x, y, yaw) for x, y in walk[1:]]
        self.reached = 0
        self.horizon = n
        self.slots = {"frames": _frames_slot(n)}

    @property
    def target(self) -> SceneObject:
        return self.objects[0]

    def _judge_step(self) -> None:
        if self.reached >= len(self.frames):
            return
        if self.near(self.target, self.frames[self.reached]):
            self.reached += 1
            return
        others = [i + 1 for i, f in enumerate(self.frames) if self.near(self.target, f)]
        what = f"frame {others[0]} instead of frame {self.reached + 1}" if others else "no frame"
        self.fail(f"the step matched {what}")

    def _check_success(self) -> tuple[bool, float]:
        self._update()
        progress = self.reached / len(self.frames)
        return (not self.failed and self.reached >= len(self.frames)), progress


@peria_env("StackObjFollow")
class StackObjFollow(StrictVimaEnv):
    """Stack objects on a bottom object in the order shown frame by frame, with no mistake.

    **Task Description:**
    "Stack objects in this order {frames}." (VIMA-Bench ``follow_order``): frame i shows the first i
    movers stacked on the bottom object; each step must build the next frame.  The bottom object and
    the distractor stay where they are.  Horizon: the movers (2-8).

    **Randomizations:**
    - a bottom object and 2-8 movers of the level's ``STACK_SHAPES`` (block, pentagon; hexagon,
      round at L2) and one distractor of any dragged shape, dragged textures, every (shape, texture)
      pair different
    - every object placed with :meth:`~VimaEnv.sample_pose`; movers from the ``TALL_FROM``-th (4th)
      on keep their footprint ``TALL_CLEARANCE`` (20 cm) from the bottom object's centre
    - each mover keeps its start yaw in the frames
    - shapes, textures and levels: :class:`~peria_envs.tasks.vima.base.VimaEnv`

    **Success Conditions:**
    - after each step the next frame holds: each of the first i movers on the one below (centres
      within ``STACK_XY_TOL``, one slab, ``shapes.THICKNESS``, higher within ``STACK_Z_TOL``) and
      nothing else on the top; after the last step all movers are stacked in order
    - fails (``info["fail"]``) on a step that does not build the next frame, when an object leaves
      ``workspace.REACH`` or falls off the table
    - progress: the frames built / movers
    """

    TEMPLATE = "Stack objects in this order {frames}."
    HORIZON = (2, 8)
    FAMILY = "follow"
    ORACLE = oracle.StackFollowOracle
    MOVERS = (2, 8)

    def stack_shapes(self) -> tuple[str, ...]:
        names = tuple(s for s in self.vima_attributes()["dragged_shapes"] if s in STACK_SHAPES)
        if not names:  # pragma: no cover - every level holds a flat shape
            raise ValueError(f"level {self.level} has no stackable shape")
        return names

    def _sample_objects(self, rng: np.random.Generator) -> list[VimaObjectSpec]:
        m = sample_count(rng, *self.MOVERS)
        stack = self.sample_specs(rng, m + 1, shapes_from=self.stack_shapes(), role="dragged")
        return stack + self.sample_specs(rng, 1, role="distractor", taken=stack)

    def _sample(self, rng: np.random.Generator) -> None:
        keep_out: list = []
        for i, spec in enumerate(self.object_specs):
            # movers picked next to a tall stack lie TALL_CLEARANCE away from it (see the constants)
            tall = spec.role == "dragged" and i >= TALL_FROM
            self.put(i, *self.sample_pose(rng, spec.shape, keep_out=keep_out if tall else ()))
            if i == 0:
                bx0, by0 = (float(v) for v in self.objects[0].xy())
                keep_out = [Point(bx0, by0).buffer(TALL_CLEARANCE)]
        stack = [o for o in self.objects if o.attrs["role"] == "dragged"]
        bottom, movers = stack[0], stack[1:]
        start = {o.id: (float(o.xy()[0]), float(o.xy()[1]), o.yaw()) for o in movers}
        bx, by = (float(v) for v in bottom.xy())
        for i, o in enumerate(movers):  # frame i: the stack after step i
            # movers keep their yaw: stacking needs no alignment, and no wrist turn is safest
            self.set_pose_now(o, bx, by, start[o.id][2], z=(i + 1) * shapes.THICKNESS + 0.0005)
            self.prompt_assets[f"frame_{i + 1}"] = self.scene_asset()
        for o in movers:
            self.set_pose_now(o, *start[o.id])
        self.bottom, self.movers = bottom, movers
        self.stacked = 0
        self.horizon = len(movers)
        self.slots = {"frames": _frames_slot(len(movers))}

    # ------------------------------------------------------------------ rules
    @staticmethod
    def is_on(upper: SceneObject, lower: SceneObject) -> bool:
        """``upper`` rests on ``lower``: centres within STACK_XY_TOL, one slab thickness higher."""
        d = float(np.linalg.norm(upper.xy() - lower.xy()))
        dz = upper.z() - lower.z() - shapes.THICKNESS
        return d <= STACK_XY_TOL and abs(dz) <= STACK_Z_TOL

    def stack_matches(self, k: int) -> bool:
        """Whether the scene shows frame ``k``: the first k movers stacked in order, no other on top."""
        chain = [self.bottom, *self.movers[:k]]
        if not all(self.is_on(chain[i + 1], chain[i]) for i in range(k)):
            return False
        top = chain[-1]
        return not any(self.is_on(o, top) for o in self.objects if o not in chain)

    def _judge_step(self) -> None:
        if self.stacked >= len(self.movers):
            return
        if self.stack_matches(self.stacked + 1):
            self.stacked += 1
        else:
            self.fail(f"the step did not build frame {self.stacked + 1}")

    def _check_success(self) -> tuple[bool, float]:
        self._update()
        progress = self.stacked / len(self.movers)
        done = self.stacked >= len(self.movers) and self.stack_matches(len(self.movers))
        return (not self.failed and done), progress


__all__ = ["FollowMotionObj", "StackObjFollow", "MOTION_POINTS", "STACK_SHAPES", "STACK_XY_TOL"]
