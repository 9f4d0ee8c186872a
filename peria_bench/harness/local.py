"""Local worker processes (``--workers K``): the shared pool of ``peria_envs.workers`` running episodes.

Each worker keeps its envs and runs the agent in a child process of its own (``agent_process``),
built once; a dying or hanging worker or agent process costs one episode (recorded as a failure
with its reason), not the run.
"""

from __future__ import annotations

import os
from dataclasses import asdict
from typing import Any

from peria_bench.harness.agent_process import AgentProcess, AgentStartError
from peria_bench.harness.episode import EpisodeResult, RunConfig, WorkItem, failure
from peria_bench.harness.runner import EpisodeRunner, agent_info, build_agent
from peria_envs.workers import WorkerPool, WorkerStartError


class _WorkerState:
    """What a worker process holds: the runner with its envs, and the agent, which runs in a child
    process of its own (``agent_process``) unless ``isolate=False``."""

    def __init__(self, agent_blob: bytes, config: RunConfig, isolate: bool = True):
        import peria_envs  # noqa: F401  (registers the envs)

        if isolate:
            self.agent = AgentProcess(agent_blob, timeout=config.agent_timeout, memory_mb=config.agent_memory_mb)
        else:
            self.agent = build_agent(agent_blob)
        self.runner = EpisodeRunner(self.agent, config)

    def close(self) -> None:
        self.runner.close()
        self.agent.close()


def _init_worker(agent_blob: bytes, config: RunConfig) -> tuple[_WorkerState, dict[str, Any]]:
    state = _WorkerState(agent_blob, config)
    return state, agent_info(state.agent)


def _run_item(state: _WorkerState, item: WorkItem, _report) -> dict[str, Any]:
    return asdict(state.runner.run(item))


def _fatal_message(tb: str) -> str:
    """A worker's failure to build the agent, as one line (the whole traceback with PERIA_BENCH_DEBUG=1)."""
    if os.environ.get("PERIA_BENCH_DEBUG"):
        return f"the agent could not be built in a worker:\n{tb}"
    last = [line for line in tb.strip().splitlines() if line.strip()][-1]
    last = last.removeprefix(f"{AgentStartError.__module__}.{AgentStartError.__name__}: ")  # the agent's own line
    return f"the agent could not be built in a worker: {last} (PERIA_BENCH_DEBUG=1 shows the traceback)"


def run_local(
    agent_blob: bytes, config: RunConfig, items: list[WorkItem], workers: int, on_result, on_start=None,
    episode_timeout: float | None = None,
) -> dict[str, Any]:
    """Run items on ``workers`` processes; a dying or hanging worker costs one episode, not the run."""
    pool = WorkerPool(
        _init_worker, (agent_blob, config), _run_item, workers, on_start=on_start, timeout=episode_timeout,
        on_death=lambda item, reason: on_result(failure(item, reason, config.planner)),
        daemon=False,  # a worker starts its agent's process (daemonic processes may not have children)
    )
    try:
        info = pool.run(items, lambda payload: on_result(EpisodeResult.from_dict(payload)))
    except WorkerStartError as exc:
        raise RuntimeError(_fatal_message(exc.traceback)) from None
    return info or {}


__all__ = ["run_local"]
