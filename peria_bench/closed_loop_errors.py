"""What an actor does wrong in closed loop, step by step: replays a run's episodes through the
harness (``run_episode``, the same seeds, planner and actor) and sorts every primitive by which
object it moved, read from the env's privileged annotations before and after the step:

- ``named``: the object the oracle would have picked moved (the step's pick was right);
- ``wrong, same colour``: another object of the named object's colour moved instead (the actor read
  the colour word but not the name: a letter's shape, a block's size or position);
- ``wrong, other colour``: another object moved;
- ``nothing``: no object moved more than ``MOVED_M`` (the grasp missed).

A ``named`` step is also split by whether the oracle's next sub-instruction differs from this one
(``placed``: the step was done) or repeats it (``misplaced``; also a step after which the env ends
the episode unsolved).  An episode is *stuck* when one
sub-instruction is given three or more times.  The annotations are read by this tool only: the
agent sees what the harness shows it (docs/cliport.md, "Closed-loop errors").

    python -m peria_bench.closed_loop_errors cliport/letters/language_roles \\
        --run leaderboards/cliport/letters/runs/language_roles --episodes 20 --out errors.json
"""

from __future__ import annotations

import argparse
import collections
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

#: an object counts as moved when its table position changed by more than this (metres)
MOVED_M = 0.01
KINDS = ("named, placed", "named, misplaced", "wrong, same colour", "wrong, other colour", "nothing")


class StepLog(gym.Wrapper):
    """Keeps each step's annotations before and after, and the action taken."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.steps: list[dict[str, Any]] = []
        self._ann: dict[str, Any] = {}

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.steps, self._ann = [], info.get("annotations") or {}
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        after = info.get("annotations") or {}
        self.steps.append({"before": self._ann, "after": after, "action": np.asarray(action, dtype=float),
                           "failed_end": bool(terminated) and not bool(info.get("success", False))})
        self._ann = after
        return obs, reward, terminated, truncated, info


def _positions(ann: dict[str, Any]) -> dict[str, np.ndarray]:
    return {o["id"]: np.asarray(o["position"][:2], dtype=float) for o in ann.get("objects", [])}


def classify(before: dict[str, Any], after: dict[str, Any], failed_end: bool = False) -> dict[str, Any]:
    """One step's kind (:data:`KINDS`) and what it moved, from the annotations around it;
    ``failed_end``: the env ended the episode at this step, unsolved (a task that fails on a wrong
    move); such a step is never done.  An episode cut at the step limit is not ended by the env."""
    pos0, pos1 = _positions(before), _positions(after)
    colour = {o["id"]: o.get("color") for o in before.get("objects", [])}
    pick = np.asarray(before["next_action"][:2], dtype=float)
    named = min(pos0, key=lambda k: float(np.linalg.norm(pos0[k] - pick)))
    moved = {k: float(np.linalg.norm(pos1[k] - pos0[k])) for k in pos0 if k in pos1}
    mover = max(moved, key=moved.get) if moved else None
    if mover is None or moved[mover] <= MOVED_M:
        kind = "nothing"
    elif moved.get(named, 0.0) > MOVED_M:
        same = after.get("next_subinstruction") == before.get("next_subinstruction")
        kind = "named, misplaced" if same or failed_end else "named, placed"
    else:
        kind = "wrong, same colour" if colour.get(mover) == colour.get(named) else "wrong, other colour"
    return {"kind": kind, "subinstruction": before.get("next_subinstruction"), "named": named,
            "moved": mover if kind != "nothing" else None}


def summarise(episodes: list[dict[str, Any]]) -> dict[str, Any]:
    """Counts of step kinds, over all steps and over the failed episodes, and stuck episodes."""
    kinds = collections.Counter(s["kind"] for e in episodes for s in e["steps"])
    failed = [e for e in episodes if not e["success"]]
    in_failed = collections.Counter(s["kind"] for e in failed for s in e["steps"])
    stuck = sum(max(collections.Counter(s["subinstruction"] for s in e["steps"]).values(), default=0) >= 3
                for e in failed)
    return {"episodes": len(episodes), "success": sum(e["success"] for e in episodes), "stuck": int(stuck),
            "steps": {k: kinds.get(k, 0) for k in KINDS}, "steps_in_failed": {k: in_failed.get(k, 0) for k in KINDS}}


def replay(checkpoint: str, run: Path, episodes: int, agent_name: str | None = None) -> list[dict[str, Any]]:
    """Replays ``episodes`` episodes of ``run``, evenly spaced over its log so that every task is
    visited, with the run's agent arguments and env settings (``results.json``'s config); an episode
    the run reran (``--retry-errors``) is replayed once, as rerun."""
    from peria_bench import agents
    from peria_bench.harness.episode import run_episode
    from peria_bench.harness.results_log import read_log
    from peria_envs.env_cache import EnvCache

    config = json.loads((run / "results.json").read_text())["config"]
    planner = config.get("planner")
    agent = agents.load(agent_name or config.get("agent", "cliport"), checkpoint=checkpoint, **config.get("agent_kwargs", {}))
    kw = {**agent.spec.env_kwargs(), **config.get("env_kwargs", {"level": config.get("level", "L1")})}
    rows = list({r.key: r for r in read_log(run / "episodes.jsonl")}.values())
    n = min(episodes, len(rows))
    shadowed = planner in ("oracle-image", "oracle-both")
    cache = EnvCache(max_envs=3)  # the runner's cache: an env is built once per task, not per episode
    out = []
    try:
        for r in [rows[i * len(rows) // n] for i in range(n)]:
            env = StepLog(cache.get(r.env_id, kw, "main"))
            make_shadow = (lambda env_id=r.env_id: cache.get(env_id, kw, "shadow")) if shadowed else None
            res, _ = run_episode(env, agent, r.env_id, r.index, r.seed, run_seed=r.run_seed, planner=planner,
                                 make_shadow=make_shadow)
            steps = [classify(s["before"], s["after"], s["failed_end"])
                     for s in env.steps if s["before"].get("next_action") is not None]
            out.append({"env_id": r.env_id, "seed": r.seed, "success": bool(res.success),
                        "logged_success": bool(r.success), "steps": steps})
    finally:
        cache.close()
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m peria_bench.closed_loop_errors", description=__doc__.split("\n\n")[0])
    p.add_argument("checkpoint", help="the actor (a CLIPort checkpoint name or folder) the run used")
    p.add_argument("--run", required=True, type=Path, help="a run folder (results.json + episodes.jsonl)")
    p.add_argument("--episodes", type=int, default=20, help="N episodes of the run, evenly spaced over its rows")
    p.add_argument("--agent", default=None, help="the agent's name (default: the run's)")
    p.add_argument("--out", type=Path, default=None, help="write the per-step kinds and the summary here (JSON)")
    a = p.parse_args(argv)
    if not (a.run / "episodes.jsonl").is_file():
        p.error(f"{a.run} has no episodes.jsonl")
    eps = replay(a.checkpoint, a.run, a.episodes, a.agent)
    summary = summarise(eps)
    agree = sum(e["success"] == e["logged_success"] for e in eps)
    summary["replay_agrees_with_run"] = f"{agree} of {len(eps)}"
    print(json.dumps(summary, indent=1))
    if a.out is not None:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps({"checkpoint": a.checkpoint, "run": str(a.run), "summary": summary,
                                     "episodes": eps}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
