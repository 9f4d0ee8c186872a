"""StackObjFollow with a fixed number of movers: how often the oracle builds the whole stack.

Why: the catalog's horizon reaches 8 movers, a 9-slab (27 cm) stack, and the arm's wrist and
forearm pass beside a stack that tall when they come down to a pick next to it.  This script
measures the oracle on such stacks with and without the sampler's keep-out around the stack
(``vima_follow.TALL_CLEARANCE``), which is how that constant was chosen.

    .venv/bin/python benchmarks/tall_stacks.py --movers 8 --seeds 0-59 --clearance 0.2
    .venv/bin/python benchmarks/tall_stacks.py --movers 8 --seeds 0-59 --clearance 0   # no keep-out

Prints one JSON line per episode and a summary line; writes nothing.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym

import peria_envs  # noqa: F401  (registers the envs)
from peria_envs.tasks.vima import follow as vima_follow


def _seeds(text: str) -> list[int]:
    if "-" in text:
        lo, hi = (int(v) for v in text.split("-"))
        return list(range(lo, hi + 1))
    return [int(v) for v in text.split(",")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--movers", type=int, default=8, help="movers per episode (the horizon)")
    ap.add_argument("--seeds", default="0-59", help="'a-b' (inclusive) or a comma list")
    ap.add_argument("--level", default="L1")
    ap.add_argument("--clearance", type=float, default=vima_follow.TALL_CLEARANCE,
                    help="keep-out radius (m) around the stack for late movers; 0 disables it")
    args = ap.parse_args()
    if not 2 <= args.movers <= 8:
        ap.error("--movers must be 2-8 (the catalog's horizon)")
    # the episode sampler reads these module and class constants at reset
    vima_follow.TALL_CLEARANCE = args.clearance
    if args.clearance <= 0:
        vima_follow.TALL_FROM = 10**6
    vima_follow.StackObjFollow.MOVERS = (args.movers, args.movers)
    vima_follow.StackObjFollow.HORIZON = (args.movers, args.movers)
    env = gym.make("PERIA/StackObjFollow-v0", level=args.level)
    u = env.unwrapped
    ok = 0
    seeds = _seeds(args.seeds)
    t0 = time.time()
    for seed in seeds:
        env.reset(seed=seed)
        steps, events = 0, []
        while steps < u.horizon and not u.failed:
            step = u.plan_next()
            if step is None:
                break
            env.step(step.action)
            steps += 1
            events += [e for e in u.last_primitive.events if e != "grasped"]
        success = bool(u._check_success()[0])
        ok += success
        print(json.dumps({"seed": seed, "movers": u.horizon, "steps": steps, "success": success,
                          "failure": u.failure_reason, "events": events}), flush=True)
    print(json.dumps({"summary": f"{ok}/{len(seeds)}", "movers": args.movers, "clearance": args.clearance,
                      "level": args.level, "seconds": round(time.time() - t0, 1)}))
    env.close()


if __name__ == "__main__":
    main()
