"""The envs one process keeps: the one cache behind ``peria-bench run`` and ``peria-bench collect``.

Creating an env costs ~0.4 s (the first one in a process ~10 s), so a worker keeps its most
recently used few.  A cache belongs to whoever made it (a worker process, one ``evaluate`` call,
one collection); nothing here is a module-level handle an agent could reach.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any


def cache_key(env_id: str, kwargs: dict[str, Any], slot: str = "main") -> tuple:
    """The key of an env: its id, slot and keyword arguments (by ``repr``, so lists are hashable)."""
    return (env_id, slot, tuple(sorted((k, repr(v)) for k, v in kwargs.items())))


class EnvCache:
    """The most recently used envs of a process, least recently used closed first.

    ``slot`` tells apart two envs of the same id and settings that must not be shared, e.g. the
    harness's episode env and the shadow env that replays it for ground-truth keyframes.
    """

    def __init__(self, max_envs: int = 2):
        self.max_envs = max_envs
        self.envs: OrderedDict[tuple, Any] = OrderedDict()

    def get(self, env_id: str, kwargs: dict[str, Any], slot: str = "main"):
        import gymnasium as gym

        import peria_envs  # noqa: F401  (registers the envs)

        key = cache_key(env_id, kwargs, slot)
        if key in self.envs:
            self.envs.move_to_end(key)
            return self.envs[key]
        while len(self.envs) >= self.max_envs:
            _, old = self.envs.popitem(last=False)
            old.close()
        env = gym.make(env_id, **kwargs)
        self.envs[key] = env
        return env

    def close(self) -> None:
        for env in self.envs.values():
            env.close()
        self.envs.clear()


__all__ = ["EnvCache", "cache_key"]
