"""Reference agents: the privileged oracle (upper bound) and a uniform random agent (floor).

For planning-versus-acting studies the harness also has oracle *planners* (``--planner
oracle-language|oracle-image|oracle-both``) that feed ground-truth plans to any agent through
``info["plan"]``; see ``docs/harness.md``.
"""

from __future__ import annotations

import zlib
from typing import TYPE_CHECKING, Any

import numpy as np

from peria_agents.base import Agent, AgentSpec, Plan

if TYPE_CHECKING:
    from peria_envs.camera import TopCamera


class OracleAgent(Agent):
    """Replays the env's expert: the ground-truth next primitive from the privileged annotations."""

    name = "oracle"
    spec = AgentSpec(privileged=True)
    plans_in = "language"

    def plan(self, obs, info: dict[str, Any]) -> Plan | None:
        ann = info.get("annotations") or {}
        return Plan(subinstruction=ann.get("next_subinstruction"))

    def act(self, obs, info: dict[str, Any]) -> np.ndarray:
        ann = info.get("annotations")
        if ann is None:
            raise RuntimeError("the oracle needs privileged annotations; run it through the harness")
        if ann.get("next_action") is None:
            raise RuntimeError("the oracle has no next step (the task is done or unsolvable from here)")
        return np.asarray(ann["next_action"], dtype=np.float32)


class RandomAgent(Agent):
    """Uniform pick and place points over the workspace (a chance-level floor).

    The stream is reseeded per episode from the agent seed, the prompt and the first image, so an
    episode's actions depend only on the episode, never on what ran before in the worker.
    """

    name = "random"

    def __init__(self, seed: int = 0):
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)

    def reset(self, instruction, obs, info) -> None:
        key = zlib.crc32(np.ascontiguousarray(obs["top_rgb"]).tobytes(), zlib.crc32(instruction.encode()))
        self.rng = np.random.default_rng([self.seed, key])

    def act(self, obs, info) -> np.ndarray:
        from peria_envs import workspace as W

        def point():
            return [self.rng.uniform(W.X_MIN, W.X_MAX), self.rng.uniform(W.Y_MIN, W.Y_MAX), self.rng.uniform(-np.pi / 2, np.pi / 2)]

        return np.asarray(point() + point(), dtype=np.float32)


def _fold(a: float) -> float:
    """An angle folded into [-pi/4, pi/4) (square blocks look the same every quarter turn)."""
    return (a + np.pi / 4) % (np.pi / 2) - np.pi / 4


class GoalDiffAgent(Agent):
    """A learning-free *image-goal* low-level policy: pick where the subgoal image lost an object,
    place where it gained one.

    It reads ``info["plan"].subgoal_image`` (from an image planner, e.g. ``--planner oracle-image``),
    finds the two regions that differ between the current top-down image and the subgoal, matches
    them by colour (the picked object's colour leaves one region and appears in the other), and
    turns their centroids into table coordinates with the top camera's calibration; yaws come from
    the regions' minimum-area rectangles.  Without a subgoal image it acts like ``random``.  It is a
    reference for studies that separate acting from planning, not a strong policy.
    """

    name = "goal-diff"
    THRESHOLD = 2  # max channel difference that counts as a change (renders are exact: unchanged pixels differ by 0)
    MIN_PIXELS = 2

    def __init__(self, seed: int = 0):
        self.fallback = RandomAgent(seed)
        self._cams: dict[tuple[int, int], TopCamera] = {}

    def reset(self, instruction, obs, info) -> None:
        self.fallback.reset(instruction, obs, info)

    def _regions(self, cur: np.ndarray, goal: np.ndarray, close: int = 7) -> list[dict[str, Any]]:
        import cv2

        diff = np.abs(cur.astype(np.int16) - goal.astype(np.int16)).max(axis=-1)
        raw = (diff > self.THRESHOLD).astype(np.uint8)
        # a block placed on a same-coloured bowl or block changes only its outline: close the slivers
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (close, close))
        mask = cv2.morphologyEx(raw, cv2.MORPH_CLOSE, kernel)
        n, labels, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
        out = []
        for i in range(1, n):
            if stats[i, cv2.CC_STAT_AREA] < self.MIN_PIXELS:
                continue
            vs, us = np.nonzero(labels == i)
            pts = np.stack([us, vs], axis=1).astype(np.float32)
            (_, _), (_, _), angle = cv2.minAreaRect(pts)
            changed = raw[vs, us] > 0
            out.append({
                "uv": (float(cents[i][0]) + 0.5, float(cents[i][1]) + 0.5),
                "area": int(stats[i, cv2.CC_STAT_AREA]),
                "cur": cur[vs, us][changed].astype(np.float64).mean(axis=0),
                "goal": goal[vs, us][changed].astype(np.float64).mean(axis=0),
                "angle": float(np.deg2rad(angle)),
            })
        if len(out) < 2 and close < 15:
            return self._regions(cur, goal, close=15)
        return sorted(out, key=lambda r: -r["area"])[:6]

    def act(self, obs, info) -> np.ndarray:
        from peria_envs import workspace as W

        plan = info.get("plan")
        goal = None if plan is None else plan.subgoal_image
        cur = np.asarray(obs["top_rgb"])
        if goal is None or np.asarray(goal).shape != cur.shape:
            return self.fallback.act(obs, info)
        regions = self._regions(cur, np.asarray(goal))
        if len(regions) < 2:
            return self.fallback.act(obs, info)

        def merged(rs):  # everything else that changed is where the object went
            wts = np.array([r["area"] for r in rs], dtype=np.float64)
            uv = tuple(np.average([r["uv"] for r in rs], axis=0, weights=wts))
            return {"uv": uv, "goal": np.average([r["goal"] for r in rs], axis=0, weights=wts),
                    "angle": rs[int(np.argmax(wts))]["angle"]}

        options = [(regions[i], merged([r for j, r in enumerate(regions) if j != i])) for i in range(2)]
        if regions[0]["area"] >= 2 * sum(r["area"] for r in regions[1:]):
            # the pick spot changes over the whole footprint; a same-coloured target only at the outline
            pick, place = options[0]
        else:  # the picked object's colour is in the pick region before and in the place region after
            pick, place = min(options, key=lambda pp: float(np.linalg.norm(pp[0]["cur"] - pp[1]["goal"])))
        from peria_envs.camera import TopCamera

        h, w = cur.shape[:2]
        cam = self._cams.setdefault((w, h), TopCamera(w, h))

        def table(r, z):
            x, y = cam.pixel_to_table(*r["uv"], z=z)
            return float(np.clip(x, W.X_MIN, W.X_MAX)), float(np.clip(y, W.Y_MIN, W.Y_MAX))

        def yaw(r):  # image angle -> table yaw (the image is the table mirrored: u ~ -y, v ~ -x)
            a = r["angle"]
            return _fold(float(np.arctan2(-np.cos(a), -np.sin(a))))

        pick_yaw = yaw(pick)
        place_yaw = float(np.clip(pick_yaw + _fold(yaw(place) - pick_yaw), -np.pi, np.pi))
        return np.asarray([*table(pick, 0.02), pick_yaw, *table(place, 0.04), place_yaw], dtype=np.float32)
