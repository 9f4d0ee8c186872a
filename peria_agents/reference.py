"""Reference agents: the privileged oracle (upper bound) and a uniform random agent (floor).

For planning-versus-acting studies the harness also has oracle *planners* (``--planner
oracle-language|oracle-image|oracle-both``) that feed ground-truth plans to any agent through
``info["plan"]``; see ``docs/harness.md``.
"""

from __future__ import annotations

import zlib
from typing import Any

import numpy as np

from peria_agents.base import Agent, AgentSpec, Plan


class OracleAgent(Agent):
    """Replays the env's expert: the ground-truth next primitive from the privileged annotations."""

    name = "oracle"
    spec = AgentSpec(privileged=True)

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
