"""Ray backend for ``peria-bench collect --backend ray``: the same units, run by Ray actors.

Each actor is one process (``num_cpus=1``) that keeps its envs between units, exactly like a
local worker (the Ray pool of ``peria_envs.ray_pool``, which the harness's Ray backend uses too).  Actors may run on other machines that do not see the output folder, so they return
each shard's bytes (the HDF5 file is written to the actor's local disk first, then read back) and
the driver commits them; the files are byte-identical to the local backend's.

Connect to a running cluster with ``--ray-address auto`` (or ``RAY_ADDRESS``); without one, a local
cluster with ``workers`` CPUs is started and shut down again.  Ray is an optional dependency
(``pip install 'peria-bench[ray]'``): it is ~240 MB installed and only this backend needs it.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any


def _init_actor(cfg) -> tuple[Any, None]:
    from peria_data.collect import _init_worker

    return _init_worker(cfg)


def _run_unit(state, unit, _report):
    from peria_data.collect import run_unit

    return run_unit(state.cfg, unit, envs=state.envs, commit_to=None)


def run_units(cfg: Any, units: list, workers: int, on_result: Callable, address: str | None = None) -> None:
    """Run ``units`` on ``workers`` Ray actors; ``on_result`` gets each unit's result (with bytes)."""
    try:
        import ray
    except ImportError:
        raise SystemExit(
            "error: --backend ray needs Ray: pip install 'peria-bench[ray]' (or pip install ray)"
        ) from None
    if not units:
        return
    started = False
    if not ray.is_initialized():
        address = address or os.environ.get("RAY_ADDRESS")
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        started = True
    try:
        # forward the test fault hook to actors (a local cluster inherits the driver's env anyway)
        env_vars = {k: v for k, v in os.environ.items() if k.startswith("PERIA_COLLECT_")}
        opts: dict[str, Any] = {"num_cpus": 1}
        if env_vars:
            opts["runtime_env"] = {"env_vars": env_vars}
        from peria_envs.ray_pool import RayPool

        RayPool(_init_actor, (cfg,), _run_unit, workers, actor_options=opts).run(units, on_result)
    finally:
        if started:
            ray.shutdown()


__all__ = ["run_units"]
