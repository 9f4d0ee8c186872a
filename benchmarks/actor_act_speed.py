"""CPU seconds of one plan-free act step (one primitive's decision) of committed CLIPort actors.

``python benchmarks/actor_act_speed.py cliport/letters/language_roles cliport/letters/language_prior``
loads each actor by name and times ``ActorPolicy.act`` on one synthetic 128x96 RGB-D frame with a
Letters sub-instruction (and the frame as its subgoal, for goal-conditioned actors), on
``--threads`` threads, after one warm-up call. It prints JSON: seconds per act for each actor, and
each one's ratio to the first actor, measured in the same run (issue 17: under 0.2 s on CPU).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

TEXT = "move the cyan letter e to the right of the red letter b"


def act_seconds(name: str, reps: int) -> float:
    from baselines.cliport.agent import CLIPortAgent

    agent = CLIPortAgent(checkpoint=name, threads=torch.get_num_threads())
    rng = np.random.default_rng(0)
    obs = {"top_rgb": rng.integers(0, 255, (96, 128, 3), dtype=np.uint8),
           "top_depth": np.full((96, 128, 1), 1.0, np.float32)}
    text = TEXT if agent.cfg.uses_text else None
    goal = obs["top_rgb"] if agent.cfg.uses_goal else None
    agent.policy.act(obs, text, goal)
    t = time.perf_counter()
    for _ in range(reps):
        agent.policy.act(obs, text, goal)
    return (time.perf_counter() - t) / reps


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("actors", nargs="+", help="committed actor names (the first is the baseline of the ratios)")
    ap.add_argument("--reps", type=int, default=20)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    secs = {n: act_seconds(n, a.reps) for n in a.actors}
    base = secs[a.actors[0]]
    print(json.dumps({"threads": a.threads, "reps": a.reps,
                      "seconds_per_act": {n: round(s, 4) for n, s in secs.items()},
                      "ratio_to_first": {n: round(s / base, 2) for n, s in secs.items()}}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
