"""Ground-truth subgoal keyframes for the image planners and for scoring agents' subgoal images.

Env rollouts are bitwise deterministic per (seed, actions), so replaying the agent's actions in a
second env with the episode's seed and executing the oracle's next step there gives the keyframe
the oracle would reach from the agent's own state.
"""

from __future__ import annotations

import time

import numpy as np


def _same_actions(a: list[np.ndarray], b: list[np.ndarray]) -> bool:
    return len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))


class GroundTruthKeyframes:
    """Ground-truth subgoal keyframes: a shadow env replays the agent's actions, then the oracle's step.

    When the agent then takes exactly the oracle's action, the shadow is already in the agent's
    state and nothing is replayed; otherwise the shadow is reset with the episode seed and replays.
    ``desync`` counts replays whose image differs from the real env's (it should stay 0).
    """

    def __init__(self, make_env, seed: int):
        self._make_env = make_env
        self.env = None
        self.seed = seed
        self.actions: list[np.ndarray] = []
        self.applied: list[np.ndarray] | None = None
        self.desync = 0
        self.seconds = 0.0

    def record(self, action) -> None:
        self.actions.append(np.array(action, copy=True))

    def keyframe(self, next_action, current_obs: dict[str, np.ndarray] | None = None) -> np.ndarray:
        t0 = time.perf_counter()
        if self.env is None:
            self.env = self._make_env()
        if self.applied is None or not _same_actions(self.applied, self.actions):
            obs, _ = self.env.reset(seed=self.seed)
            self.applied = []
            for a in self.actions:
                obs = self.env.step(a)[0]
                self.applied.append(a)
            if current_obs is not None and not np.array_equal(obs["top_rgb"], current_obs["top_rgb"]):
                self.desync += 1
        a = np.asarray(next_action, dtype=np.float32)  # what the oracle agent would send
        obs = self.env.step(a)[0]
        self.applied.append(a)
        self.seconds += time.perf_counter() - t0
        return np.asarray(obs["top_rgb"]).copy()


__all__ = ["GroundTruthKeyframes"]
