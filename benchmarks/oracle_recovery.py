"""Oracle from off-plan states: perturb a fresh episode, then let the oracle finish it.

    .venv/bin/python benchmarks/oracle_recovery.py --tasks vima --episodes 50 --perturb 2 --workers 2 --out results/oracle_recovery_vima_L1

Why: the oracle (``plan_next``) is meant to solve a task from *any* state, not only along its own
plan; the L1 runs only ever show it its own states.  Each episode here starts at an L1 layout,
then ``--perturb`` seeded off-plan primitives are executed before the oracle takes over:

* pick-and-place tasks: a random object is moved to a free spot of a random table area, with the
  oracle's own move for that object (Blocks&Bowls: any clear block, ``step_to_region``; Letters:
  any letter, ``step_to_area``; VIMA: a task object or a distractor, ``free_pose_for`` /
  ``step_move``);
* sweep tasks: a random small block (swept or distractor) is pushed 4-9 cm in a random direction,
  ending at least 3 cm inside the workspace (a block pushed off the task's table region is out of
  the task, not a state to recover from).

The two strict-order VIMA tasks (FollowMotionObj, StackObjFollow) are left out: by VIMA-Bench's
rules any off-plan move there is already a failure, so no later state is solvable.  Episodes
that a perturbation itself ends (a sweep that crossed the line, an object dropped into the goal)
are counted apart.  The oracle then gets ``2 * horizon + 4`` primitives (the env's own step limit,
horizon + 2 counted from the reset, would include the perturbations; it is ignored here).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

STRICT = ("PERIA/FollowMotionObj-v0", "PERIA/StackObjFollow-v0")


def perturbation(env, rng: np.random.Generator):
    """One seeded off-plan action for the current state, or None if none could be built."""
    from peria_envs import workspace

    u = env.unwrapped
    if getattr(u, "PRIMITIVE", "pick_place") == "push":
        blocks = [o for o in u.objects if o.attrs.get("role") in ("swept", "distractor")]
        r, m = workspace.REACH, 0.01  # inside the reach, float32 rounding included
        for _ in range(20):
            obj = blocks[int(rng.integers(len(blocks)))]
            theta = float(rng.uniform(-math.pi, math.pi))
            d = np.array([math.cos(theta), math.sin(theta)])
            start = obj.xy() - 0.045 * d
            end = obj.xy() + float(rng.uniform(0.04, 0.09)) * d
            w = workspace.WORKSPACE  # the block stays on the task's table region, the blade within reach
            on_table = w.x_min + 0.03 <= end[0] <= w.x_max - 0.03 and w.y_min + 0.03 <= end[1] <= w.y_max - 0.03
            if on_table and r.x_min + m <= start[0] <= r.x_max - m and r.y_min + m <= start[1] <= r.y_max - m:
                yaw = math.atan2(d[1], d[0])
                return np.array([*start, yaw, *end, yaw], dtype=np.float32), f"push {obj.id}"
        return None
    from peria_envs.oracles.blocks_bowls import BlocksBowlsOracle
    from peria_envs.oracles.letters import LettersOracle

    oracle = u.oracle
    if isinstance(oracle, BlocksBowlsOracle):  # any clear block (a tower's top, not what is under it)
        movable, move = [b for b in u.blocks() if u.is_clear(b)], oracle.step_to_region
    elif isinstance(oracle, LettersOracle):
        movable, move = list(u.letters()), oracle.step_to_area
    else:  # VIMA: the task's objects and the distractors
        movable = [o for o in u.objects if o.attrs.get("role") in ("dragged", "distractor")]

        def move(obj, region):
            spot = oracle.free_pose_for(obj, region)
            return None if spot is None else oracle.step_move(obj, *spot, f"to the {region.name}", region.name)
    order = rng.permutation(len(movable))
    areas = [a for a in workspace.AREAS.values() if "area" in a.name]
    for i in order:
        obj = movable[int(i)]
        region = areas[int(rng.integers(len(areas)))]
        step = move(obj, region)
        if step is not None:
            return step.action, f"move {obj.id} to the {region.name}"
    return None


def run_task(env_id: str, episodes: int, perturb: int, seed: int, level: str, only: int | None = None) -> dict:
    """Episodes ``0..episodes-1`` of ``env_id`` (or just episode ``only``), each perturbed then solved."""
    import gymnasium as gym

    from peria_envs.splits import episode_seed

    env = gym.make(env_id, obs_mode="none", level=level)
    out = {"episodes": 0, "ended_by_perturbation": 0, "no_perturbation": 0, "oracle_success": 0,
           "oracle_attempts": 0, "failures": []}
    for i in range(episodes) if only is None else [only]:
        s = episode_seed(seed, env_id, i)
        rng = np.random.default_rng([seed, i, 7])
        _, info = env.reset(seed=s)
        out["episodes"] += 1
        ended, done_moves = False, []
        for _ in range(perturb):
            p = perturbation(env, rng)
            if p is None:
                break
            _, _, term, trunc, info = env.step(p[0])
            done_moves.append(p[1])
            if term or trunc:
                ended = True
                break
        if ended:
            out["ended_by_perturbation"] += 1
            continue
        if not done_moves:
            out["no_perturbation"] += 1
            continue
        out["oracle_attempts"] += 1
        budget = 2 * int(env.unwrapped.horizon) + 4
        ok = False
        for _ in range(budget):
            step = env.unwrapped.plan_next()
            if step is None:
                break
            _, _, term, trunc, info = env.step(step.action)
            if info["success"]:
                ok = True
                break
            if term:  # a failure rule fired; truncation is ignored: the budget above replaces the step limit
                break
        out["oracle_success"] += int(ok)
        if not ok:
            out["failures"].append({"seed": s, "perturbations": done_moves, "progress": float(info["progress"]),
                                    "reason": info.get("failure_reason") or ("no plan" if step is None else "budget")})
    env.close()
    return out


def _register() -> None:
    import peria_envs  # noqa: F401  (registers the envs in a worker process)


def main() -> None:
    import peria_envs  # noqa: F401  (registers the envs)
    from peria_envs.registration import select as _env_ids

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tasks", default="vima")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--perturb", type=int, default=2, help="off-plan primitives before the oracle takes over")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--level", default="L1")
    ap.add_argument("--out", default=None, help="folder for results.json")
    ap.add_argument("--workers", type=int, default=1, help="processes (one task each at a time)")
    args = ap.parse_args()
    ids = [t for t in _env_ids(args.tasks) if t not in STRICT]
    from tqdm import tqdm

    t0 = time.time()
    per_task = {}
    if args.workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=args.workers, initializer=_register) as pool:
            futures = {e: pool.submit(run_task, e, args.episodes, args.perturb, args.seed, args.level) for e in ids}
            for env_id in tqdm(ids, desc="tasks"):
                per_task[env_id] = futures[env_id].result()
    else:
        for env_id in tqdm(ids, desc="tasks"):
            per_task[env_id] = run_task(env_id, args.episodes, args.perturb, args.seed, args.level)
    print(f"| task | episodes | ended by the perturbation | oracle success after {args.perturb} off-plan moves |")
    print("|---|---:|---:|---:|")
    for env_id, r in per_task.items():
        n = r["oracle_attempts"]
        rate = f"{r['oracle_success']}/{n} ({100 * r['oracle_success'] / n:.0f}%)" if n else "-"
        print(f"| {env_id.split('/')[1]} | {r['episodes']} | {r['ended_by_perturbation']} | {rate} |")
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "results.json").write_text(json.dumps({"args": vars(args), "seconds": time.time() - t0,
                                                      "per_task": per_task}, indent=1) + "\n")


if __name__ == "__main__":
    main()
