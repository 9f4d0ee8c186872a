"""Ray actors (``--backend ray``): the shared Ray pool of ``peria_envs.ray_pool`` running episodes.

Each actor builds the agent once and keeps its envs (the Ray twin of a local worker process); a
dead actor or an episode past the timeout costs one episode, recorded as a failure.
"""

from __future__ import annotations

import os
import sys
from typing import Any

from peria_bench.harness.episode import EpisodeResult, RunConfig, WorkItem, failure
from peria_bench.harness.local import _init_worker, _run_item
from peria_envs.workers import WorkerStartError


def init_ray(workers: int, address: str | None = None) -> None:
    """Start a local cluster of ``workers`` CPUs (or connect to ``address``) unless Ray is up already."""
    import ray

    if ray.is_initialized():
        return
    prefixes = (sys.prefix, sys.base_prefix)  # the interpreter's own paths come with it
    paths = [p for p in sys.path if p and os.path.isdir(p) and not p.startswith(prefixes) and "site-packages" not in p]
    env_vars = {"PYTHONPATH": os.pathsep.join([os.getcwd(), *paths, os.environ.get("PYTHONPATH", "")])}
    for k in ("VK_ICD_FILENAMES",):
        if k in os.environ:
            env_vars[k] = os.environ[k]
    kwargs: dict[str, Any] = {"address": address, "include_dashboard": False, "log_to_driver": False,
                              "runtime_env": {"env_vars": env_vars}}
    if address is None:
        kwargs["num_cpus"] = workers
    ray.init(**kwargs)


def run_ray(
    agent_blob: bytes, config: RunConfig, items: list[WorkItem], workers: int, on_result, on_start=None,
    address: str | None = None, episode_timeout: float | None = None,
) -> dict[str, Any]:
    """Run items on ``workers`` Ray actors (a local cluster unless ``address`` is given)."""
    from peria_envs.ray_pool import RayPool

    init_ray(workers, address)
    pool = RayPool(
        _init_worker, (agent_blob, config), _run_item, workers, on_start=on_start, timeout=episode_timeout,
        on_death=lambda item, reason: on_result(failure(item, reason, config.planner)),
        on_error=lambda item, exc: on_result(
            failure(item, f"worker error: {str(exc).splitlines()[0]}", config.planner)),
    )
    try:
        return pool.run(items, lambda payload: on_result(EpisodeResult.from_dict(payload))) or {}
    except WorkerStartError as exc:
        raise RuntimeError(f"the agent could not be built in a Ray worker: {exc}") from exc


__all__ = ["init_ray", "run_ray"]
