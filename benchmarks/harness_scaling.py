"""Harness throughput: oracle episodes per minute with 1 and 2 local worker processes and with Ray.

    .venv/bin/python benchmarks/harness_scaling.py --episodes 3 --tasks blocks_bowls

Each configuration runs the same episodes (the oracle on every task of the suite, run seed 0).
Reported per configuration: wall time including worker start-up (imports, first renderer), and
the steady-state rate, measured between the first and the last finished episode, which is what a
long evaluation sees.  Prints a markdown table (the section appended to docs/performance.md).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path


def run(config: tuple[str, int], env_ids: list[str], episodes: int) -> dict:
    from peria_bench import agents, harness

    backend, workers = config
    with tempfile.TemporaryDirectory() as tmp:
        load0 = os.getloadavg()[0]
        t0 = time.time()
        _, results = harness.evaluate(agents.AgentRef("oracle"), env_ids, episodes, 0, Path(tmp), progress=False,
                                      workers=workers, backend=backend)
        wall = time.time() - t0
        if backend == "ray":
            import ray

            ray.shutdown()
    ends = sorted(r.finished_at for r in results if r.finished_at)
    steady = (len(ends) - 1) / (ends[-1] - ends[0]) * 60 if len(ends) > 2 and ends[-1] > ends[0] else float("nan")
    return {
        "backend": backend, "workers": workers, "episodes": len(results),
        "successes": sum(r.success for r in results), "errors": sum(r.error is not None for r in results),
        "wall_s": wall, "startup_s": ends[0] - t0 if ends else float("nan"),
        "eps_per_min_total": len(results) / wall * 60, "eps_per_min_steady": steady,
        "episode_wall_s": sum(r.seconds for r in results) / len(results),
        "episode_cpu_s": sum(r.cpu_seconds for r in results) / len(results),
        "load_before": load0, "load_after": os.getloadavg()[0],
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--tasks", default="blocks_bowls")
    p.add_argument("--episodes", type=int, default=3, help="episodes per task")
    p.add_argument("--configs", default="local:1,local:2,ray:1,ray:2")
    p.add_argument("--json", default=None, help="also write the raw numbers here")
    args = p.parse_args(argv)

    from peria_envs.registration import select as _env_ids

    env_ids = _env_ids(args.tasks)
    configs = [(c.split(":")[0], int(c.split(":")[1])) for c in args.configs.split(",")]
    rows = []
    for c in configs:
        r = run(c, env_ids, args.episodes)
        rows.append(r)
        print(json.dumps(r), flush=True)
    base = {r["backend"]: r for r in rows if r["workers"] == 1}
    print()
    print("| backend | workers | episodes | success | wall s | start-up s | episodes/min (incl. start-up) | "
          "episodes/min (steady) | speed-up vs 1 worker (steady) | s/episode wall (CPU) | load avg before/after |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    for r in rows:
        b = base.get(r["backend"]) or base.get("local")
        sp = r["eps_per_min_steady"] / b["eps_per_min_steady"] if b else float("nan")
        print(f"| {r['backend']} | {r['workers']} | {r['episodes']} | {r['successes']}/{r['episodes']} | {r['wall_s']:.0f} | "
              f"{r['startup_s']:.0f} | {r['eps_per_min_total']:.1f} | {r['eps_per_min_steady']:.1f} | {sp:.2f}x | "
              f"{r['episode_wall_s']:.2f} ({r['episode_cpu_s']:.2f}) | {r['load_before']:.1f} / {r['load_after']:.1f} |")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
