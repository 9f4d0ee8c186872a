"""Seconds per LISA decision (skill choice + the skill-conditioned actor's pick and place), batch 1.

The committed ``lisa/<domain>`` acts on ``--n`` test keyframes of a dataset after one warm-up call,
through the agent's own decision path (``LISAAgent._decide``). The height map is flat (the dataset's
keyframes are RGB here): the figure is a timing, not an accuracy.

    python benchmarks/lisa_costs.py --data runs/data/blocks_bowls --n 5
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python benchmarks/lisa_costs.py", description=__doc__.split("\n")[0])
    p.add_argument("--data", required=True, help="a PERIA dataset folder (its test keyframes are acted on)")
    p.add_argument("--domain", default="blocks_bowls")
    p.add_argument("--n", type=int, default=5, help="timed decisions (after one warm-up)")
    p.add_argument("--out", default=None, help="write the report as JSON here")
    a = p.parse_args(argv)
    if a.n < 1:
        p.error("--n must be at least 1")
    torch.set_num_threads(1)
    from baselines.lisa.agent import LISAAgent
    from peria_agents.components import corpora
    from peria_bench.provenance import machine

    agent = LISAAgent(threads=1)
    agent.reset("Put the blocks in the bowls with matching colors.", {}, {"domain": a.domain})
    before, _, _ = corpora.edits(a.data, "test", (128, 96), limit_episodes=4)
    if len(before) < a.n + 1:
        p.error(f"{a.data}: {len(before)} test primitives in the first 4 episodes, need {a.n + 1}")
    flat = np.full((96, 128, 1), 0.8, np.float32)
    obs = [{"top_rgb": before[i].permute(1, 2, 0).numpy(), "top_depth": flat} for i in range(a.n + 1)]
    agent._decide(obs[0])
    wall, cpu = time.perf_counter(), time.process_time()
    for o in obs[1:]:
        agent._decide(o)
    report = {"domain": a.domain, "n": a.n, "threads": 1, "machine": machine(),
              "wall_s": (time.perf_counter() - wall) / a.n, "cpu_s": (time.process_time() - cpu) / a.n}
    print(f"lisa decision: {report['cpu_s']:.3f} CPU-s  {report['wall_s']:.3f} s wall")
    if a.out:
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(json.dumps(report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
