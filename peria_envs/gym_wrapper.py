"""The Gymnasium face of a PERIA env: numpy, unbatched outputs for the primitive control mode.

Imported by :func:`peria_envs.registration.make` when an env is built, never by ``import
peria_envs`` (it needs torch and ManiSkill).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch
from mani_skill.utils.registration import REGISTERED_ENVS


class PeriaGymWrapper(gym.Wrapper):
    """Numpy, unbatched outputs for one CPU env; privileged ``info`` entries kept as Python objects."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        base = env.unwrapped
        self.observation_space = base.single_observation_space
        self.action_space = base.single_action_space

    @staticmethod
    def _obs(obs: dict) -> dict:
        return {k: v[0].cpu().numpy() if isinstance(v, torch.Tensor) else v for k, v in obs.items()}

    @staticmethod
    def _info(info: dict) -> dict:  # noqa: D401 - converts tensors to Python scalars
        out: dict[str, Any] = {}
        for k, v in info.items():
            if isinstance(v, torch.Tensor):
                v = v.cpu().numpy()
                v = v.reshape(-1)[0].item() if v.size == 1 else v
            out[k] = v
        return out

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        info = self._info(info)
        info["keyframes"] = list(self.env.unwrapped.keyframes)
        return self._obs(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(np.asarray(action))
        info = self._info(info)
        info["keyframes"] = list(self.env.unwrapped.keyframes)
        return (
            self._obs(obs),
            float(reward[0]) if isinstance(reward, torch.Tensor) else float(reward),
            bool(terminated[0]),
            bool(truncated[0]),
            info,
        )

    def render(self):
        return self.env.unwrapped.render_front()


def make_registered(env_id: str, **kwargs: Any) -> gym.Env:
    """Build ``env_id`` from ManiSkill's registry (its task module already imported)."""
    if env_id not in REGISTERED_ENVS:
        raise gym.error.UnregisteredEnv(f"{env_id} is not a registered PERIA env")
    env = REGISTERED_ENVS[env_id].make(**kwargs)
    if getattr(env, "primitive_mode", False):
        return PeriaGymWrapper(env)
    return env


__all__ = ["PeriaGymWrapper", "make_registered"]
