"""Running work items in one process: envs from the agent's spec, recordings, the in-process backend."""

from __future__ import annotations

import os
import pickle
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

from peria_agents.base import Agent, AgentSpec, exposes_plans
from peria_bench.harness.episode import EpisodeResult, RunConfig, WorkItem, run_episode, task_name
from peria_bench.recording import ImageRecorder
from peria_envs.env_cache import EnvCache
from peria_envs.workers import run_inline


class EpisodeRunner:
    """Runs work items in one process: builds envs from the agent's spec and caches recent ones."""

    def __init__(self, agent: Agent, config: RunConfig, cache: EnvCache | None = None):
        self.agent = agent
        self.config = config
        self.cache = cache if cache is not None else EnvCache(max_envs=3)
        self._owns_cache = cache is None

    def env_kwargs(self) -> dict[str, Any]:
        kw = dict(self.agent.spec.env_kwargs())
        kw.update(self.config.env_kwargs)
        return kw

    def env(self, env_id: str, shadow: bool = False):
        return self.cache.get(env_id, self.env_kwargs(), "shadow" if shadow else "main")

    def run(self, item: WorkItem) -> EpisodeResult:
        planner = self.config.planner
        out = Path(self.config.out) if self.config.out else None
        try:
            env = self.env(item.env_id)
        except Exception as exc:
            r = EpisodeResult(item.env_id, item.index, item.seed, False, 0.0, 0, 0, "", run_seed=item.run_seed)
            r.error = f"env creation failed: {type(exc).__name__}: {exc}"
            return r
        needs_shadow = planner in ("oracle-image", "oracle-both") or exposes_plans(self.agent)
        make_shadow = (lambda: self.env(item.env_id, shadow=True)) if needs_shadow else None
        recorder = ImageRecorder() if (item.images and out is not None) else None
        result, vid = run_episode(env, self.agent, item.env_id, item.index, item.seed, recorder,
                                  run_seed=item.run_seed, planner=planner, make_shadow=make_shadow,
                                  video=item.video and out is not None)
        result.worker = f"pid{os.getpid()}"
        result.finished_at = round(time.time(), 3)
        if out is not None:
            self._save_recordings(result, item, out, recorder, vid)
        return result

    @staticmethod
    def _save_recordings(result: EpisodeResult, item: WorkItem, out: Path, recorder, vid) -> None:
        try:
            if recorder is not None and recorder.tops:
                recorder.save(out / "images", task_name(item.env_id))
            if vid is not None:
                outcome = "success" if result.success else "fail"
                rel = Path("videos") / f"{task_name(item.env_id)}_s{item.run_seed}_e{item.index}_{outcome}.mp4"
                vid.save(out / rel, outcome)
                result.video = str(rel)
        except Exception as exc:  # recording must never lose the episode
            result.error = result.error or f"recording failed: {type(exc).__name__}: {exc}"

    def close(self) -> None:
        if self._owns_cache:
            self.cache.close()


def build_agent(agent_blob: bytes) -> Agent:
    """The agent a worker runs: a pickled :class:`Agent`, or an ``AgentRef`` built here."""
    from peria_bench.agents import AgentRef

    obj = pickle.loads(agent_blob)
    return obj.build() if isinstance(obj, AgentRef) else obj


def agent_info_spec(spec: AgentSpec) -> dict[str, Any]:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(spec).items()}


def agent_info(agent: Agent) -> dict[str, Any]:
    return {"name": agent.name, "spec": agent_info_spec(agent.spec)}


def _run_item(runner: EpisodeRunner, item: WorkItem, _report) -> EpisodeResult:
    return runner.run(item)


def run_inprocess(agent: Agent, config: RunConfig, items: list[WorkItem], on_result, on_start=None,
                  envs: EnvCache | None = None) -> dict[str, Any]:
    """Run items in this process; ``envs`` (the caller's cache) keeps envs between calls."""
    runner = EpisodeRunner(agent, config, cache=envs)
    try:
        run_inline(runner, _run_item, items, on_result, on_start=on_start)
    finally:
        runner.close()
    return agent_info(agent)


__all__ = ["EpisodeRunner", "agent_info", "agent_info_spec", "build_agent", "run_inprocess"]
