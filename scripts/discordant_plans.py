"""Pool paired planner runs through two actors, and count how many planned steps are the oracle's
in the episodes each actor alone won.

    python scripts/discordant_plans.py --a roles600 --b objects \\
        leaderboards/par/runs/bb_{L1,L2,L3}_{A} leaderboards/embodiedgpt/runs/bb_{L1,L2,L3}_{A}

Each RUN is a folder name with ``{A}`` where the two run variants differ; its ``episodes.jsonl``
files are joined on (env, run seed, index). Prints the pooled successes, the discordant counts with
the exact two-sided McNemar p, and, per outcome, the planned steps whose ``subinstruction`` equals
the step's ``gt_subinstruction``.
"""

from __future__ import annotations

import argparse
import json
from math import comb
from pathlib import Path


def load(folder: str) -> dict[tuple, dict]:
    rows = (json.loads(line) for line in (Path(folder) / "episodes.jsonl").read_text().splitlines() if line)
    return {(e["env_id"], e["run_seed"], e["index"]): e for e in rows}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="+", help="run folders with {A} in place of the variant")
    ap.add_argument("--a", required=True, help="the first variant (e.g. roles600)")
    ap.add_argument("--b", required=True, help="the second variant (e.g. objects)")
    args = ap.parse_args(argv)
    wins = {"a": 0, "b": 0}
    only_a = only_b = 0
    steps = {k: [0, 0] for k in ("only a won", "only b won", "both won")}
    for run in args.runs:
        a, b = load(run.replace("{A}", args.a)), load(run.replace("{A}", args.b))
        for key, ea in a.items():
            eb = b[key]
            wins["a"] += bool(ea["success"])
            wins["b"] += bool(eb["success"])
            if ea["success"] == eb["success"] and not ea["success"]:
                continue
            outcome = "both won" if ea["success"] and eb["success"] else "only a won" if ea["success"] else "only b won"
            only_a += outcome == "only a won"
            only_b += outcome == "only b won"
            plan = (ea if outcome != "only b won" else eb)["plan_steps"]
            steps[outcome][0] += sum(p["subinstruction"] == p["gt_subinstruction"] for p in plan)
            steps[outcome][1] += len(plan)
    n = only_a + only_b
    p = min(1.0, 2 * sum(comb(n, k) for k in range(min(only_a, only_b) + 1)) / 2 ** n) if n else 1.0
    print(f"successes: {args.a} {wins['a']}, {args.b} {wins['b']}; only {args.a} won {only_a}, only {args.b} won {only_b}, "
          f"exact McNemar p = {p:.3g}")
    for k, (same, total) in steps.items():
        print(f"{k}: {same} of {total} planned steps are the oracle's")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
