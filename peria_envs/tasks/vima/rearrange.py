"""VIMA-BENCH rearrangement: RearrangeObjtoGoal and RearrangeObjtoGoalthenRestore.

VIMA-Bench's ``rearrange`` / ``rearrange_then_restore`` (``rearrangement/rearrange_base.py``,
``require_memory/rearrange_then_restore.py``): the prompt shows a goal *scene*; targets must be
brought within a position tolerance of their goal (position only, yaw free), distractors must not
sit on a goal, and a distractor may start on a target's goal (VIMA's "distractor conflict") so it
has to be moved away first.  The restore variant then has every object put back where it started.

Tolerance: VIMA's ``pos_eps = 0.1`` is for a 0.5 m x 1.0 m workspace and ~0.1-0.15 m objects; our
workspace is 0.42 m x 0.56 m with 5.5-7 cm objects, so :data:`POS_EPS` is 0.05 m: under half the
distance between two goals (footprints are laid out >= 3 cm apart, so centres are >= ~8 cm
apart), i.e. a position matches at most one goal, and well above the arm's ~1 cm place error.

Failure (VIMA ``check_success(...).failure``): an object of the episode leaves the reachable
table (VIMA's ``_valid_workspace``) or falls off it.  ``info["fail"]`` then terminates the episode
with success False (ManiSkill's termination rule; ``info["failure"]`` is the same flag and
``info["failure_reason"]`` says why), see :class:`StrictVimaEnv`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from peria_envs import workspace
from peria_envs.oracles import vima_goals as oracle
from peria_envs.oracles.vima_goals import Pose2
from peria_envs.registration import peria_env
from peria_envs.scene_objects import SceneObject
from peria_envs.tasks.common import LayoutError, sample_count
from peria_envs.tasks.vima.base import LAYOUT_GAP, VimaEnv, VimaObjectSpec
from peria_envs.vima import shapes

#: Position tolerance of a goal (metres); VIMA's pos_eps = 0.1 scaled to our table (module doc).
POS_EPS = 0.05
#: Below this height an object has fallen off the table (VIMA: left the valid workspace).
FALLEN_Z = -0.05
#: Probability that a distractor starts on a target's goal (VIMA: 0.3 / 0.5 / 0.7 by difficulty).
DISTRACTOR_CONFLICT_RATE = 0.5


class StrictVimaEnv(VimaEnv):
    """A VIMA env with VIMA's failure rules: a ``failed`` flag reported as ``info["fail"]``.

    Its oracles (``oracles/vima_goals.py``) judge the step (:meth:`judge`) before planning and
    plan nothing once the episode has failed.

    Why a judge per step: strict-order tasks (FollowMotionObj, StackObjFollow) must look at the
    state after each primitive exactly once, although ``_check_success`` runs several times per
    step (``evaluate`` and the annotation's ``plan_next``).  ``_judge_step`` is that hook.
    """

    def _reset_task(self, rng: np.random.Generator, options: dict) -> None:
        self.failed = False
        self.failure_reason: str | None = None
        self._judged_step = 0
        super()._reset_task(rng, options)

    def fail(self, reason: str) -> None:
        """Mark the episode failed (once; the first reason is kept)."""
        if not self.failed:
            self.failed, self.failure_reason = True, reason

    def judge(self) -> bool:
        """Judge the state after the latest primitive (once per primitive); True if the episode has failed.

        The oracles call this before planning: a failed episode has nothing left to do."""
        self._update()
        return self.failed

    def _update(self) -> None:
        """Judge the state after each new primitive exactly once."""
        steps = self.elapsed_steps
        if steps == self._judged_step or self.failed:
            return
        self._judged_step = steps
        for o in self.objects:
            x, y = o.xy()
            if not workspace.REACH.contains(float(x), float(y)) or o.z() < FALLEN_Z:
                self.fail(f"{self.describe(o)} left the workspace")
                return
        self._judge_step()

    def _judge_step(self) -> None:
        """Hook: task rules checked once after each primitive (may call :meth:`fail`)."""

    def evaluate(self) -> dict:
        out = super().evaluate()
        fail = bool(getattr(self, "failed", False)) and bool(self.objects)
        out["fail"] = torch.tensor([fail])  # ManiSkill terminates on it
        out["failure"] = torch.tensor([fail])  # VIMA's name (as the sweep tasks)
        return out

    def get_info(self) -> dict:
        info = super().get_info()
        if self.primitive_mode and self.objects and self.failed:
            info["failure_reason"] = self.failure_reason
        return info

    # ------------------------------------------------------------------ shared sampling
    def sample_specs(self, rng: np.random.Generator, n: int, shapes_from: tuple[str, ...] | None = None,
                     role: str = "dragged", taken: list[VimaObjectSpec] = ()) -> list[VimaObjectSpec]:
        """``n`` dragged-object specs whose (shape, texture) pairs differ from each other and ``taken``."""
        attrs = self.vima_attributes()
        shape_names = tuple(shapes_from or attrs["dragged_shapes"])
        textures = attrs["dragged_textures"]
        used = {(s.shape, s.texture) for s in taken}
        out: list[VimaObjectSpec] = []
        while len(out) < n:
            pair = (str(rng.choice(shape_names)), str(rng.choice(textures)))
            if pair in used:
                continue
            used.add(pair)
            out.append(VimaObjectSpec(role, *pair))
        return out

    # ------------------------------------------------------------------ goal geometry
    @staticmethod
    def near(obj: SceneObject, pose: Pose2, eps: float = POS_EPS) -> bool:
        """Position-only goal match (VIMA): the object's centre within ``eps`` of the goal."""
        x, y = obj.xy()
        return math.hypot(float(x) - pose[0], float(y) - pose[1]) <= eps

    def goal_footprint(self, obj: SceneObject, pose: Pose2):
        return shapes.footprint(obj.attrs["shape"], *pose)

    def place_off_goals(self, rng: np.random.Generator, index: int, goal_fps: list[Any]) -> SceneObject:
        x, y, yaw = self.sample_pose(rng, self.object_specs[index].shape, keep_out=goal_fps)
        return self.put(index, x, y, yaw)


@peria_env("RearrangeObjtoGoal")
class RearrangeObjtoGoal(StrictVimaEnv):
    """Rearrange objects to the goal setup shown in a scene image.

    **Task Description:**
    "Rearrange objects to this setup {scene}." (VIMA-Bench ``rearrange``): ``{scene}`` shows the
    targets at their goal poses; each target goes to its goal position (yaw free), and no distractor
    may end on a goal.  Horizon: the targets, + 1 when a distractor starts on a goal (2-5).

    **Randomizations:**
    - 2-4 targets and 1-2 distractors: dragged shapes and dragged textures of the level, every
      (shape, texture) pair different
    - the goal poses: every target placed with :meth:`~VimaEnv.sample_pose`, then rendered as
      ``{scene}`` (targets only)
    - with probability ``DISTRACTOR_CONFLICT_RATE`` (0.5) the first distractor starts centred on a
      random target's goal, at a random yaw; every other object starts with its footprint
      ``LAYOUT_GAP`` off every goal footprint
    - shapes, textures and levels: :class:`~peria_envs.tasks.vima.base.VimaEnv`

    **Success Conditions:**
    - every target's centre is within ``POS_EPS`` (5 cm) of its goal position, and no distractor's
      centre within ``POS_EPS`` of a goal
    - fails (``info["fail"]``, the episode ends unsuccessful) when an object leaves
      ``workspace.REACH`` or falls below ``FALLEN_Z``
    - progress: the fraction of these target and distractor conditions that hold
    """

    TEMPLATE = "Rearrange objects to this setup {scene}."
    HORIZON = (2, 5)
    FAMILY = "rearrange"
    ORACLE = oracle.RearrangeOracle
    TARGETS = (2, 4)
    DISTRACTORS = (1, 2)

    def _sample_objects(self, rng: np.random.Generator) -> list[VimaObjectSpec]:
        n_t = sample_count(rng, *self.TARGETS)
        n_d = sample_count(rng, *self.DISTRACTORS)
        targets = self.sample_specs(rng, n_t, role="dragged")
        return targets + self.sample_specs(rng, n_d, role="distractor", taken=targets)

    def target_indices(self) -> list[int]:
        return [i for i, s in enumerate(self.object_specs) if s.role == "dragged"]

    def distractor_indices(self) -> list[int]:
        return [i for i, s in enumerate(self.object_specs) if s.role == "distractor"]

    def _sample(self, rng: np.random.Generator) -> None:
        self._sample_rearrangement(rng)
        self.horizon = len(self.target_indices()) + int(self.conflict is not None)

    def _sample_rearrangement(self, rng: np.random.Generator) -> None:
        """Goal scene first (rendered), then the start layout; fills goals and conflict."""
        tis, dis = self.target_indices(), self.distractor_indices()
        # 1. the goal setup: targets only (what the {scene} image shows)
        goal_pose: dict[int, Pose2] = {}
        for i in tis:
            goal_pose[i] = self.sample_pose(rng, self.object_specs[i].shape)
            self.put(i, *goal_pose[i])
        self.prompt_assets["scene"] = self.scene_asset()
        goal_objs = list(self.objects)
        goal_fps = [self.footprint(o).buffer(LAYOUT_GAP) for o in goal_objs]
        # 2. the start layout: maybe a distractor on a target's goal, targets and others off goals
        self.objects = []
        self._park_all()
        self.conflict: tuple[int, int] | None = None  # (distractor index, target index)
        if dis and rng.random() < DISTRACTOR_CONFLICT_RATE:
            d, t = dis[0], int(rng.choice(tis))
            gx, gy, _ = goal_pose[t]
            self.put(d, gx, gy, float(rng.uniform(-math.pi, math.pi)))
            if not workspace.WORKSPACE.contains(gx, gy):  # pragma: no cover - goals lie inside
                raise LayoutError("conflict outside the workspace")
            self.conflict = (d, t)
        for i in tis:
            self.place_off_goals(rng, i, goal_fps)
        for d in dis:
            if self.conflict is None or d != self.conflict[0]:
                self.place_off_goals(rng, d, goal_fps)
        self._check_conflict_fits(goal_objs)
        by_index = {o.attrs["index"]: o for o in self.objects}
        self.objects = [by_index[i] for i in range(len(self.object_specs))]  # index order
        self.goals: dict[str, Pose2] = {by_index[i].id: goal_pose[i] for i in tis}
        self.slots = {}

    def _check_conflict_fits(self, goal_objs: list[SceneObject]) -> None:
        """The conflicting distractor must not overlap a start footprint (sample_pose keeps gaps)."""
        if self.conflict is None:
            return
        d = next(o for o in self.objects if o.attrs["index"] == self.conflict[0])
        fp = self.footprint(d).buffer(LAYOUT_GAP / 2)
        for o in self.objects:
            if o is not d and self.footprint(o).intersects(fp):
                raise LayoutError("conflicting distractor overlaps a start pose")

    # ------------------------------------------------------------------ success
    def target_objects(self) -> list[SceneObject]:
        return [o for o in self.objects if o.id in self.goals]

    def distractor_objects(self) -> list[SceneObject]:
        return [o for o in self.objects if o.id not in self.goals]

    def goal_setup_reached(self) -> tuple[bool, float]:
        """VIMA's rearrange success: every target near its goal, no distractor near a goal."""
        done = [self.near(o, self.goals[o.id]) for o in self.target_objects()]
        clear = [not any(self.near(d, p) for p in self.goals.values()) for d in self.distractor_objects()]
        items = done + clear
        return all(items), sum(items) / len(items)

    def _check_success(self) -> tuple[bool, float]:
        self._update()
        ok, progress = self.goal_setup_reached()
        if self.failed:
            return False, progress
        return ok, progress


@peria_env("RearrangeObjtoGoalthenRestore")
class RearrangeObjtoGoalthenRestore(RearrangeObjtoGoal):
    """Rearrange objects to the goal setup, then put every object back where it started.

    **Task Description:**
    "Rearrange objects to this setup {scene} and then restore." (VIMA-Bench
    ``rearrange_then_restore``): first the goal setup of :class:`RearrangeObjtoGoal`, then every
    object, distractors included, back at its start.  Horizon: twice that of
    :class:`RearrangeObjtoGoal` (4-10).

    **Randomizations:**
    - as :class:`RearrangeObjtoGoal`

    **Success Conditions:**
    - the goal setup of :class:`RearrangeObjtoGoal` held after some step (``goal_reached``, latched),
      and after it every object's centre is within ``POS_EPS`` of its start position
    - fails as :class:`RearrangeObjtoGoal`
    - progress: half the goal setup's progress until it is reached, then 0.5 + half the fraction of
      objects back at their start
    """

    TEMPLATE = "Rearrange objects to this setup {scene} and then restore."
    HORIZON = (3, 10)
    FAMILY = "rearrange"
    ORACLE = oracle.RestoreOracle

    def _sample(self, rng: np.random.Generator) -> None:
        self._sample_rearrangement(rng)
        self.starts: dict[str, Pose2] = {o.id: (float(o.xy()[0]), float(o.xy()[1]), o.yaw()) for o in self.objects}
        self.goal_reached = False
        c = int(self.conflict is not None)
        self.horizon = 2 * len(self.goals) + 2 * c

    def _judge_step(self) -> None:
        if not self.goal_reached and self.goal_setup_reached()[0]:
            self.goal_reached = True

    def restored(self) -> tuple[bool, float]:
        done = [self.near(o, self.starts[o.id]) for o in self.objects]
        return all(done), sum(done) / len(done)

    def _check_success(self) -> tuple[bool, float]:
        self._update()
        if not self.goal_reached:
            return False, 0.5 * self.goal_setup_reached()[1]
        ok, progress = self.restored()
        if self.failed:
            return False, 0.5 + 0.5 * progress
        return ok, 0.5 + 0.5 * progress


__all__ = ["POS_EPS", "RearrangeObjtoGoal", "RearrangeObjtoGoalthenRestore", "StrictVimaEnv"]
