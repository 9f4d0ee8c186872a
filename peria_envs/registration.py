"""Registration of PERIA envs with ManiSkill and Gymnasium.

``@peria_env("Name")`` registers ``PERIA/Name-v0`` in ManiSkill's registry (so ManiSkill tools see
it) and in Gymnasium with an entry point that returns a standard single-env Gymnasium API (numpy,
unbatched) for the primitive control mode, and ManiSkill's batched torch API otherwise.
"""

from __future__ import annotations

from functools import partial
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from mani_skill.utils.registration import REGISTERED_ENVS, register_env

NAMESPACE = "PERIA"
#: env id -> task class, in registration order.
TASKS: dict[str, type] = {}


class PeriaGymWrapper(gym.Wrapper):
    """Numpy, unbatched outputs for one CPU env; privileged ``info`` entries kept as Python objects."""

    def __init__(self, env):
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


def make(env_id: str, **kwargs):
    """Build a PERIA env; the Gymnasium entry point of every ``PERIA/...`` id."""
    if env_id not in REGISTERED_ENVS:
        raise gym.error.UnregisteredEnv(f"{env_id} is not a registered PERIA env")
    env = REGISTERED_ENVS[env_id].make(**kwargs)
    if getattr(env, "primitive_mode", False):
        return PeriaGymWrapper(env)
    return env


def peria_env(name: str, **defaults):
    """Class decorator: register ``PERIA/<name>-v0`` with ManiSkill and Gymnasium."""

    def wrap(cls):
        env_id = f"{NAMESPACE}/{name}-v0"
        register_env(env_id, max_episode_steps=None, override=True, **defaults)(cls)
        if env_id in gym.registry:
            del gym.registry[env_id]
        gym.register(env_id, entry_point=partial(make, env_id=env_id), disable_env_checker=True)
        cls.ENV_ID = env_id
        cls.TASK_NAME = name
        TASKS[env_id] = cls
        return cls

    return wrap


def env_ids(pattern: str = "*") -> list[str]:
    """Registered PERIA env ids matching a glob on the id or the bare task name."""
    import fnmatch

    out = []
    for env_id, cls in TASKS.items():
        if fnmatch.fnmatch(env_id, pattern) or fnmatch.fnmatch(cls.TASK_NAME, pattern):
            out.append(env_id)
    return out


def select(pattern: str) -> list[str]:
    """Env ids for a comma-separated list of task names, globs or suite (domain) names, in order.

    Raises ``ValueError`` naming the known tasks when a part matches nothing.
    """
    suites = {cls.DOMAIN for cls in TASKS.values()}
    ids: list[str] = []
    for part in pattern.split(","):
        part = part.strip()
        if part in suites:
            matched = [i for i, c in TASKS.items() if c.DOMAIN == part]
        else:
            matched = env_ids(part)
        if not matched:
            known = ", ".join(c.TASK_NAME for c in TASKS.values())
            raise ValueError(f"no task matches {part!r}; known tasks: {known}")
        ids.extend(m for m in matched if m not in ids)
    return ids
