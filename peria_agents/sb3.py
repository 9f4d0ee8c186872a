"""Stable-Baselines3 adapter: any SB3 model acts as a PERIA-Bench agent.

``peria-bench run --agent sb3 --checkpoint model.zip [--agent-arg algo=PPO]`` loads the model and
asks it for one primitive per step.  Observations are the env's dict obs (``top_rgb`` is an
HxWx3 uint8 ``Box``; SB3 transposes images itself); a model trained on a ``Box`` observation gets
``top_rgb`` alone, one trained on a ``Dict`` gets the keys it knows.  A model whose action space
is ``[-1, 1]^6`` (trained through :class:`NormalizedPrimitive`, as SB3 recommends) is rescaled to
the env's ``Box(6)`` bounds; any other model's actions are clipped to them.

The agent's spec (views, image size, depth) is read from the model's observation space, so the
harness builds the env the model was trained on.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from peria_agents.base import Agent, AgentSpec


def primitive_bounds() -> tuple[np.ndarray, np.ndarray]:
    """The env's ``Box(6)`` bounds: the reachable table region and yaw in [-pi, pi]."""
    from peria_envs import workspace

    r, eps = workspace.REACH, 1e-4  # inside by a hair: float32 rounding must not leave the region
    low = np.array([r.x_min + eps, r.y_min + eps, -np.pi + eps] * 2, dtype=np.float32)
    high = np.array([r.x_max - eps, r.y_max - eps, np.pi - eps] * 2, dtype=np.float32)
    return low, high


class NormalizedPrimitive(gym.Wrapper):
    """Training wrapper: actions in ``[-1, 1]^6`` mapped to the primitive's bounds; obs keys filtered.

    ``keys`` keeps only some observation keys (default: all).  Rewards, termination and info are
    the env's (dense reward = progress increase).
    """

    def __init__(self, env: gym.Env, keys: tuple[str, ...] | None = None):
        super().__init__(env)
        self.low, self.high = primitive_bounds()
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(6,), dtype=np.float32)
        spaces = env.observation_space.spaces
        self.keys = tuple(keys) if keys else tuple(spaces)
        self.observation_space = gym.spaces.Dict({k: spaces[k] for k in self.keys})

    def _obs(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {k: obs[k] for k in self.keys}

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return self._obs(obs), info

    def step(self, action):
        a = np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)
        env_action = self.low + (a + 1.0) * 0.5 * (self.high - self.low)
        obs, reward, terminated, truncated, info = self.env.step(env_action)
        return self._obs(obs), reward, terminated, truncated, info


def _spec_from_space(space: gym.Space) -> AgentSpec:
    keys = list(space.spaces) if isinstance(space, gym.spaces.Dict) else ["top_rgb"]
    views = tuple(v for v in ("top", "front") if f"{v}_rgb" in keys or f"{v}_depth" in keys) or ("top",)
    img = space.spaces[keys[0]] if isinstance(space, gym.spaces.Dict) else space
    shape = img.shape
    hw = shape[:2] if shape[-1] in (1, 3, 4) else shape[1:]  # HWC, or CHW after SB3's transpose
    return AgentSpec(views=views, image_size=(int(hw[1]), int(hw[0])), depth=any(k.endswith("_depth") for k in keys))


class SB3Agent(Agent):
    """A stable-baselines3 model as an agent (see the module docstring)."""

    name = "sb3"

    def __init__(self, checkpoint: str | None = None, model: Any = None, algo: str = "PPO",
                 deterministic: bool = True, device: str = "cpu"):
        if model is None:
            if checkpoint is None:
                raise ValueError("the sb3 agent needs --checkpoint PATH (a model saved with model.save)")
            import stable_baselines3

            try:
                cls = getattr(stable_baselines3, algo)
            except AttributeError:
                raise ValueError(f"stable_baselines3 has no algorithm {algo!r}") from None
            model = cls.load(checkpoint, device=device)
        self.model = model
        self.checkpoint = checkpoint
        self.deterministic = deterministic
        self.spec = _spec_from_space(model.observation_space)
        space = model.action_space
        if not isinstance(space, gym.spaces.Box) or space.shape != (6,):
            raise ValueError(f"an SB3 model for PERIA-Bench needs a Box(6) action space, got {space}")
        self.normalized = bool(np.allclose(space.low, -1) and np.allclose(space.high, 1))

    def _obs(self, obs: dict[str, np.ndarray]):
        space = self.model.observation_space
        if isinstance(space, gym.spaces.Dict):
            return {k: obs[k] for k in space.spaces}
        return obs["top_rgb"]

    def act(self, obs, info) -> np.ndarray:
        action, _ = self.model.predict(self._obs(obs), deterministic=self.deterministic)
        a = np.asarray(action, dtype=np.float32).reshape(6)
        low, high = primitive_bounds()
        if self.normalized:
            a = low + (np.clip(a, -1.0, 1.0) + 1.0) * 0.5 * (high - low)
        return np.clip(a, low, high).astype(np.float32)
