"""The evaluation harness: runs agents on envs, the one place where the two meet.

- Each episode's reset seed is derived from (run seed, env id, episode index), so results do not
  depend on the number of workers or the order episodes run in.
- Agents see only the allow-listed ``info`` keys (``peria_agents.base.AGENT_INFO_KEYS``); the
  privileged annotations reach an agent only if its spec says ``privileged=True``.  The env is
  built from the agent's spec (views, image size, depth).
- With an oracle planner the harness computes the ground-truth next sub-instruction (from the
  annotations) and/or the ground-truth next keyframe (by replaying the agent's actions in a second
  env with the same seed and executing the oracle's next step there; env rollouts are bitwise
  deterministic per (seed, actions)) and hands them to the agent as ``info["plan"]``.  The same
  ground truth scores the plans of agents that expose ``plan`` (Tables 2 and 3 of the paper).
- Workers run the agent in a process of its own (``agent_process``: a small message protocol of
  reset / plan / act / close), so agent code has no handle on the simulator; an agent that
  raises, dies, hangs or runs out of memory fails its episode and a fresh agent process goes on.
  ``workers=0`` runs everything in the caller's process (no isolation).
- Modules: ``episode`` (the loop, what an agent sees, the result line), ``agent_process`` (the
  agent's process and the protocol), ``ground_truth``
  (keyframes of a replayed shadow env), ``runner`` (one process), ``local`` / ``ray_workers``
  (worker processes / Ray actors, on the pools shared with ``peria-bench collect``),
  ``results_log`` (run.json, episodes.jsonl, resume checks), ``summary`` and ``evaluate`` (the run).
- Every finished episode is appended to ``episodes.jsonl``; a rerun with the same ``--out``
  skips the episodes found there (resume).  An episode that crashes, hangs past the timeout or
  kills its worker process is recorded as a failure with its reason and never stops the run.
"""

from __future__ import annotations

from peria_bench.harness.agent_process import AgentError, AgentFailure, AgentProcess, AgentStartError
from peria_bench.harness.episode import (
    PLANNERS,
    PRIVILEGED_KEYS,
    EpisodeResult,
    RunConfig,
    WorkItem,
    failure,
    run_episode,
    task_name,
    visible_info,
    visible_obs,
)
from peria_bench.harness.evaluate import evaluate
from peria_bench.harness.ground_truth import GroundTruthKeyframes
from peria_bench.harness.local import run_local
from peria_bench.harness.ray_workers import run_ray
from peria_bench.harness.results_log import RESULTS_SCHEMA, compatible, previous_invocations, read_log
from peria_bench.harness.runner import EpisodeRunner, run_inprocess
from peria_bench.harness.summary import aggregate, summarize
from peria_envs.env_cache import EnvCache
from peria_envs.splits import episode_seed
from peria_envs.workers import Scheduler

__all__ = [
    "PLANNERS",
    "AgentError",
    "AgentFailure",
    "AgentProcess",
    "AgentStartError",
    "PRIVILEGED_KEYS",
    "RESULTS_SCHEMA",
    "EnvCache",
    "EpisodeResult",
    "EpisodeRunner",
    "GroundTruthKeyframes",
    "RunConfig",
    "Scheduler",
    "WorkItem",
    "aggregate",
    "compatible",
    "episode_seed",
    "evaluate",
    "failure",
    "previous_invocations",
    "read_log",
    "run_episode",
    "run_inprocess",
    "run_local",
    "run_ray",
    "summarize",
    "task_name",
    "visible_info",
    "visible_obs",
]
