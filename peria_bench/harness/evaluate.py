"""The run: settings, resume, the backend that runs the episodes, and ``results.json``."""

from __future__ import annotations

import json
import pickle
import time
from pathlib import Path
from typing import Any

from peria_agents.base import Agent, AgentSpec
from peria_bench import metrics
from peria_bench.harness.episode import EpisodeResult, RunConfig, WorkItem, check_planner, task_name
from peria_bench.harness.results_log import RESULTS_SCHEMA, EpisodeLog, open_folder, previous_invocations
from peria_bench.harness.runner import agent_info_spec, run_inprocess
from peria_bench.harness.summary import aggregate, summarize
from peria_envs.env_cache import EnvCache


def _config(agent, env_ids: list[str], episodes: int, seeds: list[int], env_kwargs: dict[str, Any],
            planner: str | None, workers: int, backend: str, command: str | None) -> dict[str, Any]:
    """The settings of a run, as ``results.json`` and ``run.json`` record them."""
    from peria_bench.agents import AgentRef, checkpoint_hash

    ref = agent if isinstance(agent, AgentRef) else None
    config = {
        "agent": ref.name if ref else agent.name,
        "agent_target": ref.target if ref else f"{type(agent).__module__}:{type(agent).__qualname__}",
        "agent_kwargs": dict(ref.kwargs) if ref else {},
        "checkpoint": ref.checkpoint if ref else getattr(agent, "checkpoint", None),
        "env_ids": list(env_ids),
        "episodes": episodes,
        "seeds": seeds,
        "level": env_kwargs.get("level", "train"),
        "planner": planner,
        "env_kwargs": {k: v for k, v in sorted(env_kwargs.items())},
        "workers": workers,
        "backend": backend if workers else "inprocess",
        "command": command,
    }
    config["checkpoint_sha256"] = checkpoint_hash(config["checkpoint"])
    return config


def _run_pending(agent, cfg: RunConfig, pending: list[WorkItem], on_result, *, workers: int, backend: str,
                 ray_address: str | None, episode_timeout: float | None, envs: EnvCache | None) -> dict[str, Any]:
    """Run the pending episodes on the chosen backend; the agent's name and spec as a worker saw them."""
    from peria_bench.agents import AgentRef
    from peria_bench.harness.local import run_local
    from peria_bench.harness.ray_workers import run_ray

    if workers <= 0:
        agent_obj = agent.build() if isinstance(agent, AgentRef) else agent
        return run_inprocess(agent_obj, cfg, pending, on_result, envs=envs)
    blob = pickle.dumps(agent)
    if backend == "ray":
        return run_ray(blob, cfg, pending, workers, on_result, address=ray_address, episode_timeout=episode_timeout)
    return run_local(blob, cfg, pending, workers, on_result, episode_timeout=episode_timeout)


def _declared_info(agent, name: str) -> dict[str, Any]:
    """Nothing ran in this invocation: the spec declared on the agent's class."""
    from peria_bench import agents as agents_mod
    from peria_bench.agents import AgentRef

    try:
        obj = agent if not isinstance(agent, AgentRef) else agents_mod.load_class(agent.name)
        if isinstance(getattr(obj, "spec", None), AgentSpec):
            return {"name": name, "spec": agent_info_spec(obj.spec)}
    except ValueError:
        pass
    return {}


def _provenance(config: dict[str, Any], agent_info: dict[str, Any], out: Path, resumed: int, new: int,
                wall: float, now: str) -> dict[str, Any]:
    """The provenance block, with every invocation that wrote into this folder (so a resumed run
    names all the code that ran its episodes)."""
    from peria_bench import provenance

    prov = provenance.collect(config, agent_info or None, out)
    prov["semantic_similarity"] = metrics.semantic_version()
    previous = previous_invocations(out / "results.json") if resumed else []
    prov["invocations"] = previous + [{
        "git_revision": prov["git_revision"], "git_dirty": prov["git_dirty"],
        "git_diff_sha256": prov["git_diff_sha256"], "command": config["command"],
        "episodes_run": new, "wall_seconds": round(wall, 2), "finished_utc": now,
        "workers": config["workers"], "backend": config["backend"], "env_code_sha256": prov["envs"]["env_code_sha256"],
    }]
    return prov


def _write_results(out: Path, summary: dict[str, Any], config: dict[str, Any], agent_info: dict[str, Any],
                   resumed: int, new: int, wall: float) -> None:
    payload: dict[str, Any] = dict(summary)
    payload["aggregate"] = aggregate(summary, config["seeds"])
    payload["config"] = config
    now = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    prov = _provenance(config, agent_info, out, resumed, new, wall, now)
    payload["provenance"] = prov
    payload["timing"] = {"wall_seconds_this_invocation": round(wall, 2), "episodes_this_invocation": new,
                         "episodes_resumed": resumed, "finished_utc": now,
                         "wall_seconds_total": round(sum(i["wall_seconds"] for i in prov["invocations"]), 2)}
    payload["schema"] = RESULTS_SCHEMA
    (out / "results.json").write_text(json.dumps(payload, indent=2, sort_keys=True) + "\n")


def _check(planner: str | None, backend: str) -> None:
    check_planner(planner)
    if backend not in ("local", "ray"):
        raise ValueError(f"unknown backend {backend!r}; choose local or ray")


def evaluate(
    agent: Agent | Any,
    env_ids: list[str],
    episodes: int,
    seed: int | list[int] = 0,
    out: Path | None = None,
    save_images: bool = False,
    env_kwargs: dict[str, Any] | None = None,
    progress: bool = True,
    *,
    workers: int = 0,
    backend: str = "local",
    planner: str | None = None,
    video: bool = False,
    resume: bool = True,
    retry_errors: bool = False,
    episode_timeout: float | None = None,
    ray_address: str | None = None,
    command: str | None = None,
    envs: EnvCache | None = None,
    agent_timeout: float | None = 300.0,
    agent_memory_mb: float | None = None,
) -> tuple[dict[str, Any], list[EpisodeResult]]:
    """Run ``episodes`` episodes of every env for every seed; write results.json and episodes.jsonl under ``out``.

    ``agent`` is an :class:`Agent` or an ``AgentRef`` / registered name (built in each worker).
    ``workers=0`` runs in this process (no isolation); ``workers>=1`` runs that many worker processes
    (``backend="local"``) or Ray actors (``backend="ray"``), each running the env and the agent in
    two processes (``agent_process``: ``agent_timeout`` seconds per agent call, ``agent_memory_mb``
    caps the agent process), which isolates crashes of the simulator or the agent.  With ``out`` set, episodes already in ``out/episodes.jsonl`` are skipped
    (``resume=False`` starts afresh; ``retry_errors`` reruns the ones that failed with an error).
    ``envs``: an env cache of the caller's that keeps in-process envs between calls (e.g.
    evaluation inside a training loop); without it a run's envs are closed when it ends.
    Returns (per-env summary, episode results in a fixed order).
    """
    from tqdm import tqdm

    from peria_bench import provenance
    from peria_bench.agents import AgentRef

    _check(planner, backend)
    agent = AgentRef(agent) if isinstance(agent, str) else agent
    seeds = [int(s) for s in ([seed] if isinstance(seed, int) else seed)]
    env_kwargs = dict(env_kwargs or {})
    config = _config(agent, env_ids, episodes, seeds, env_kwargs, planner, workers, backend, command)
    items = [WorkItem(e, s, i, images=save_images and s == seeds[0] and i == 0, video=video)
             for e in env_ids for s in seeds for i in range(episodes)]
    done: dict[tuple[str, int, int], EpisodeResult] = {}
    if out is not None:
        logged = {**config, "env_code_sha256": provenance.env_code_hash()}
        done = open_folder(out, logged, {it.key for it in items}, resume, retry_errors)
    pending = [it for it in items if it.key not in done]
    new: list[EpisodeResult] = []
    log = EpisodeLog(out / "episodes.jsonl" if out is not None else None)
    bar = tqdm(total=len(items), initial=len(done), disable=not progress, desc=config["agent"], unit="ep", smoothing=0.1)
    t0 = time.time()

    def on_result(r: EpisodeResult) -> None:
        new.append(r)
        log.write(r)
        bar.set_postfix_str(f"{task_name(r.env_id)} {'ok' if r.success else ('error' if r.error else 'fail')}")
        bar.update(1)

    agent_info: dict[str, Any] = {}
    try:
        if pending:
            cfg = RunConfig(env_kwargs=env_kwargs, planner=planner, out=str(out) if out is not None else None,
                            agent_timeout=agent_timeout, agent_memory_mb=agent_memory_mb)
            agent_info = _run_pending(agent, cfg, pending, on_result, workers=workers, backend=backend,
                                      ray_address=ray_address, episode_timeout=episode_timeout, envs=envs)
    finally:
        bar.close()
        log.close()
    wall = time.time() - t0
    agent_info = agent_info or _declared_info(agent, config["agent"])
    by_key = {**done, **{r.key: r for r in new}}
    results = [by_key[it.key] for it in items if it.key in by_key]
    summary = summarize(results)
    if out is not None:
        _write_results(out, summary, config, agent_info, len(done), len(new), wall)
    return summary, results
